"""Cutting a long write into short transactions."""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def runs(items: Iterable[T], group: Callable[[T], Hashable], size: int) -> Iterator[list[T]]:
    """Consecutive runs of at most ``size`` items of one ``group`` (a scene), in order: one transaction each."""
    batch: list[T] = []
    for item in items:
        if batch and (len(batch) == size or group(batch[0]) != group(item)):
            yield batch
            batch = []
        batch.append(item)
    if batch:
        yield batch
