"""Collecting the problems of an import so that all of them are reported, each with its file and field."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Problem:
    where: str
    message: str

    def __str__(self) -> str:
        return f"{self.where}: {self.message}"


@dataclass
class Problems:
    items: list[Problem] = field(default_factory=list)

    def add(self, where: str, message: str) -> None:
        self.items.append(Problem(where, message))

    def __bool__(self) -> bool:
        return bool(self.items)

    def summary(self, limit: int = 20) -> str:
        lines = [str(p) for p in self.items[:limit]]
        if len(self.items) > limit:
            lines.append(f"… and {len(self.items) - limit} more")
        return "\n".join(lines)


def read_json(path: Path, problems: Problems) -> Any | None:
    """The parsed JSON of ``path``, or None after adding why it cannot be read."""
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        problems.add(str(path), f"not readable JSON ({exc})")
        return None
    except RecursionError:
        problems.add(str(path), "not readable JSON (nested too deeply)")
        return None
