"""How labels of other tools map to (kind, product): a mapping file, or labels named ``kind/product``.

A mapping file is a JSON object whose keys are the file's labels and whose values are
``{"kind": "object|brandname|barcode", "product": "<slug>" | null}`` or null (skip that label, counted).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from labeling.formats.model import KINDS

SKIP = None


class MappingError(ValueError):
    pass


@dataclass(frozen=True)
class Target:
    kind: str
    product: str | None


@dataclass(frozen=True)
class LabelMapping:
    entries: dict[str, Target | None]

    @staticmethod
    def load(path: Path | None) -> LabelMapping:
        if path is None:
            return LabelMapping({})
        try:
            doc = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise MappingError(f"{path}: not readable JSON ({exc})") from None
        if not isinstance(doc, dict):
            raise MappingError(f"{path}: must be a JSON object of label → {{kind, product}} or null")
        entries: dict[str, Target | None] = {}
        for label, value in doc.items():
            if value is None:
                entries[label] = SKIP
                continue
            if not isinstance(value, dict) or value.get("kind") not in KINDS:
                raise MappingError(f"{path}: [{label!r}].kind must be one of {', '.join(KINDS)}")
            product = value.get("product")
            if product is not None and not isinstance(product, str):
                raise MappingError(f"{path}: [{label!r}].product must be a product slug or null")
            entries[label] = Target(value["kind"], product)
        return LabelMapping(entries)

    def resolve(self, label: str) -> Target | None:
        """The target of ``label``; None when the mapping skips it. Raises KeyError for an unknown label."""
        if label in self.entries:
            return self.entries[label]
        kind, _, product = label.partition("/")
        if kind in KINDS:
            return Target(kind, product or None)
        raise KeyError(label)
