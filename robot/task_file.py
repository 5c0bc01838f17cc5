"""APC-style task files for the placement trials: a work order in (which items of a benchmark scene's cluttered tote
go to which shelf bins), an item-location report out (where every item ended up).

The Amazon Picking Challenge 2016 gave the robot a task file ``{"bin_contents": {"bin_A": [...]}, "work_order":
[{"bin": "bin_A", "item": "..."}]}`` and took back an item-location report ``{"bins": [{"bin_id": "A", "contents":
[...]}], "tote": {"contents": [...]}}``. Ours is for the stow-like task of the brand-name paper (items in the
cluttered tote go to their target bins, brand name out)::

    {"version": 1,
     "tote": {"benchmark": "bench", "scene": "clutter-7-0003"},
     "work_order": [{"item": "cocoa-box", "bin": "A1"}, {"item": 3, "bin": "B2"}]}

An ``item`` is either a product slug — then it orders **every** instance of that product in the scene to the bin
(the scene's copies of a product are interchangeable; to send copies to different bins, name them by number) — or
an integer instance number of the scene. One instance may be ordered once: the same slug or number twice, or an
instance named both by number and by its product's slug, is refused. Bins are the cell's shelf bins (``A1`` …).

The report (:func:`location_report`)::

    {"bins": [{"bin_id": "A1", "contents": ["cocoa-box"]}, {"bin_id": "A2", "contents": []}, ...],
     "tote": {"contents": [...]}, "uncluttered": {"contents": [...]}, "elsewhere": {"contents": [...]},
     "instances": {"3": "A1", ...}}

Every error is a :class:`TaskFileError` naming the JSON path of the bad value (``work_order[2].bin: 'C9' is not a
bin of the cell (bins: A1, A2, ...)``) or, for a file that is not JSON, the line and column.
"""

from __future__ import annotations

import json
import logging
import os
import re
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

VERSION = 1
# the catalog's product slugs (server.schemas.products.SLUG_PATTERN: robot must not import server)
SLUG_RE = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")
# the places other than the shelf bins an object can end in (robot.place_check's verdicts), and the report's keys
PLACE_KEYS = {"tote": "tote", "uncluttered": "uncluttered", "floor": "elsewhere"}
_TOP_KEYS = ("version", "tote", "work_order")
_TOTE_KEYS = ("benchmark", "scene")
_LINE_KEYS = ("item", "bin")


class TaskFileError(ValueError):
    """A task file (or a work order against a scene) that cannot be carried out; the message names the JSON path."""


@dataclass(frozen=True)
class OrderLine:
    """One line of the work order: ``item`` a product slug (every instance of it) or an instance number, to ``bin``."""

    item: str | int
    bin: str


@dataclass(frozen=True)
class TaskOrder:
    """A parsed task file: the ``benchmark`` and its ``scene`` whose cluttered tote holds the items, and the work
    order's lines in the file's order."""

    benchmark: str
    scene: str
    orders: tuple[OrderLine, ...]

    def as_json(self) -> dict[str, Any]:
        """The task file's JSON object (``parse_task(order.as_json(), bins) == order``)."""
        return {
            "version": VERSION,
            "tote": {"benchmark": self.benchmark, "scene": self.scene},
            "work_order": [{"item": o.item, "bin": o.bin} for o in self.orders],
        }


def _check_bins(bins: Sequence[str]) -> list[str]:
    if isinstance(bins, str) or not bins or not all(isinstance(b, str) and b for b in bins):
        raise ValueError(f"bins: a non-empty sequence of bin names, got {bins!r}")
    return list(bins)


def _object(value: object, path: str, keys: Sequence[str]) -> Mapping[str, Any]:
    """``value`` as a JSON object with exactly ``keys`` (all required, no others)."""
    if not isinstance(value, Mapping):
        raise TaskFileError(f"{path}: expected a JSON object, got {type(value).__name__}")
    prefix = f"{path}." if path != "(top level)" else ""
    for key in value:
        if key not in keys:
            raise TaskFileError(f"{prefix}{key}: unknown key (expected: {', '.join(keys)})")
    for key in keys:
        if key not in value:
            raise TaskFileError(f"{prefix}{key}: missing")
    return value


def _name(value: object, path: str) -> str:
    if not isinstance(value, str) or not value.strip() or value != value.strip():
        raise TaskFileError(f"{path}: a non-empty name without surrounding spaces, got {value!r}")
    return value


def _item(value: object, path: str) -> str | int:
    if isinstance(value, bool) or not isinstance(value, int | str):
        raise TaskFileError(f"{path}: a product slug or an instance number, got {value!r}")
    if isinstance(value, int):
        if value < 0:
            raise TaskFileError(f"{path}: an instance number is ≥ 0, got {value}")
        return value
    if not SLUG_RE.match(value):
        raise TaskFileError(f"{path}: {value!r} is not a product slug (lower-case letters, digits, '-', '_')")
    return value


def parse_task(data: Mapping[str, Any], bins: Sequence[str]) -> TaskOrder:
    """A task file's JSON object (see the module's docstring) checked against the cell's shelf ``bins``.

    Refused with a :class:`TaskFileError` naming the JSON path: a version other than 1, unknown or missing keys,
    a tote given by its items (the ``"items"`` form is not supported: name a benchmark scene), an empty work order,
    an item that is neither a product slug nor an instance number ≥ 0, a bin that is not one of ``bins``, and an
    item ordered twice."""
    names = _check_bins(bins)
    top = _object(data, "(top level)", _TOP_KEYS)
    version = top["version"]
    if isinstance(version, bool) or version != VERSION:
        raise TaskFileError(f"version: expected {VERSION}, got {version!r}")
    tote_raw = top["tote"]
    if isinstance(tote_raw, Mapping) and "items" in tote_raw:
        raise TaskFileError("tote.items: a tote given by its items is not supported; name a benchmark and its scene")
    tote = _object(tote_raw, "tote", _TOTE_KEYS)
    benchmark, scene = _name(tote["benchmark"], "tote.benchmark"), _name(tote["scene"], "tote.scene")
    lines = top["work_order"]
    if not isinstance(lines, list):
        raise TaskFileError(f"work_order: expected a JSON array, got {type(lines).__name__}")
    if not lines:
        raise TaskFileError("work_order: empty (nothing to do)")
    orders: list[OrderLine] = []
    seen: dict[str | int, int] = {}
    for k, raw in enumerate(lines):
        line = _object(raw, f"work_order[{k}]", _LINE_KEYS)
        item = _item(line["item"], f"work_order[{k}].item")
        bin_name = line["bin"]
        if not isinstance(bin_name, str) or bin_name not in names:
            raise TaskFileError(
                f"work_order[{k}].bin: {bin_name!r} is not a bin of the cell (bins: {', '.join(names)})"
            )
        if item in seen:
            raise TaskFileError(f"work_order[{k}].item: {item!r} is ordered twice (also work_order[{seen[item]}])")
        seen[item] = k
        orders.append(OrderLine(item, bin_name))
    return TaskOrder(benchmark, scene, tuple(orders))


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise TaskFileError(f"invalid JSON: key {key!r} given twice in one object")
        out[key] = value
    return out


def load_task(path: Path, bins: Sequence[str]) -> TaskOrder:
    """The task file at ``path`` (UTF-8 JSON) parsed by :func:`parse_task`; every error message starts with the
    path, and a file that is not JSON is reported with the line and column where parsing stopped."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise TaskFileError(f"{path}: cannot read the task file: {e.strerror or e}") from e
    except UnicodeDecodeError as e:
        raise TaskFileError(f"{path}: not UTF-8 text (byte {e.start})") from e
    try:
        data = json.loads(text, object_pairs_hook=_no_duplicate_keys)
    except json.JSONDecodeError as e:
        raise TaskFileError(f"{path}: invalid JSON at line {e.lineno}, column {e.colno}: {e.msg}") from e
    except TaskFileError as e:
        raise TaskFileError(f"{path}: {e}") from e
    try:
        return parse_task(data, bins)
    except TaskFileError as e:
        raise TaskFileError(f"{path}: {e}") from e


def resolve(order: TaskOrder, scene_objects: Sequence[tuple[int, str]]) -> list[tuple[int, str]]:
    """The work order matched to the scene's objects (``scene_objects``: its ``(instance, product slug)`` pairs):
    ``(instance, bin)`` pairs in the order's order, a slug's instances ascending. An item not in the scene, or an
    instance named both by number and by its product's slug, is a :class:`TaskFileError` naming the order line
    (and listing the scene's products)."""
    products: dict[int, str] = {}
    for k, pair in enumerate(scene_objects):
        instance, slug = pair
        if isinstance(instance, bool) or not isinstance(instance, int) or not isinstance(slug, str):
            raise ValueError(f"scene_objects[{k}]: an (instance number, product slug) pair, got {pair!r}")
        if instance in products:
            raise ValueError(f"scene_objects[{k}]: instance {instance} is listed twice")
        products[instance] = slug
    listing = ", ".join(sorted(set(products.values())))
    out: list[tuple[int, str]] = []
    by: dict[int, int] = {}  # instance → the order line that claimed it
    for k, line in enumerate(order.orders):
        path = f"work_order[{k}].item"
        if isinstance(line.item, int):
            if line.item not in products:
                instances = ", ".join(f"{i} {s}" for i, s in sorted(products.items()))
                raise TaskFileError(
                    f"{path}: instance {line.item} is not in scene {order.scene} (instances: {instances or 'none'})"
                )
            matched = [line.item]
        else:
            matched = sorted(i for i, s in products.items() if s == line.item)
            if not matched:
                hint = " (an instance number is written without quotes)" if line.item.isdigit() else ""
                raise TaskFileError(
                    f"{path}: {line.item!r} is not in scene {order.scene} (its products: {listing or 'none'}){hint}"
                )
        for i in matched:
            if i in by:
                raise TaskFileError(
                    f"{path}: instance {i} ({products[i]}) is already ordered by work_order[{by[i]}] "
                    f"({order.orders[by[i]].item!r})"
                )
            by[i] = k
            out.append((i, line.bin))
    return out


def location_report(final: Mapping[int, tuple[str, str]], bins: Sequence[str]) -> dict[str, Any]:
    """The item-location report (see the module's docstring) of where every instance ended: ``final`` maps an
    instance number to (product slug, where), ``where`` a bin of ``bins`` or ``"tote"`` (the cluttered tote),
    ``"uncluttered"``, ``"floor"`` (reported under ``"elsewhere"``), as :func:`robot.place_check.judge_place` names
    it. Every bin is listed, in ``bins``'s order, even when empty; contents are product slugs by instance number."""
    names = _check_bins(bins)
    contents: dict[str, list[str]] = {name: [] for name in [*names, *PLACE_KEYS.values()]}
    instances: dict[str, str] = {}
    for instance in sorted(final):
        if isinstance(instance, bool) or not isinstance(instance, int):
            raise ValueError(f"final: instance numbers are ints, got {instance!r}")
        entry = final[instance]
        if not (isinstance(entry, tuple) and len(entry) == 2 and all(isinstance(s, str) for s in entry)):
            raise ValueError(f"final[{instance}]: a (product slug, where) pair, got {entry!r}")
        slug, where = entry
        if where not in names and where not in PLACE_KEYS:
            raise ValueError(
                f"final[{instance}]: where {where!r} is neither a bin (bins: {', '.join(names)}) nor one of "
                f"{', '.join(PLACE_KEYS)}"
            )
        contents[where if where in names else PLACE_KEYS[where]].append(slug)
        instances[str(instance)] = where
    report: dict[str, Any] = {"bins": [{"bin_id": name, "contents": contents[name]} for name in names]}
    report.update({key: {"contents": contents[key]} for key in PLACE_KEYS.values()})
    report["instances"] = instances
    return report


def write_report(path: Path, report: Mapping[str, Any]) -> None:
    """Write ``report`` as JSON to ``path`` atomically: a temporary file beside it, then :func:`os.replace`, so a
    reader sees the old report or the whole new one, never half of it."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(report, f, indent=2, allow_nan=False)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        Path(tmp).replace(path)  # os.replace: atomic on one file system
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    log.info("item-location report written to %s", path)
