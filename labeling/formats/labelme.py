"""LabelMe JSON, one file per image, exactly as labelme reads and writes it.

``group_id`` groups the parts of one instance: on export it is the label's instance (a multi-part label of
instance 0 gets a fresh group); on import shapes sharing (label, group_id) become one multi-part label.
Unknown top-level and shape keys are kept by labelme itself; we read the ones we need and ignore the rest.
A brand name's reading direction and visible fraction ride on each of its shapes (``labeling.formats.attributes``).

Pixel conventions differ (ours along pixel edges, labelme's Pillow rasteriser on integer vertices and pixel
centres): every part is converted on the way out and back on the way in (``labeling.formats.labelme_pixels``), so
that labelme rasterises our polygons to our pixels and an export read back gives the same vertices.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from labeling.formats.attributes import ReadAttributes, label_attributes, read_attributes
from labeling.formats.labelme_pixels import (
    EXACT_KEY,
    INSET_PX,
    OFFSET_KEY,
    exact_points,
    fit_points,
    from_labelme,
    rectangle_from_labelme,
)
from labeling.formats.model import ExportView
from labeling.formats.problems import Problems, read_json
from labeling.geometry import Part

LABELME_VERSION = "5.5.0"
SUPPORTED_SHAPES = ("polygon", "rectangle")


def labelme_document(view: ExportView, image_relpath: str) -> dict[str, Any]:
    shapes: list[dict[str, Any]] = []
    next_group = max((label.instance for label in view.labels), default=0) + 1
    for label in view.labels:
        group: int | None = label.instance or None
        if group is None and len(label.parts) > 1:
            group, next_group = next_group, next_group + 1
        name = f"{label.kind}/{label.product}" if label.product else label.kind
        for part in label.parts:
            points, inset = fit_points(part)
            shapes.append(
                {
                    "label": name,
                    "points": points,
                    "group_id": group,
                    "description": "",
                    "shape_type": "polygon",
                    "flags": {},
                    "mask": None,
                    **label_attributes(label),
                    **({} if inset == INSET_PX else {OFFSET_KEY: inset}),
                    EXACT_KEY: [[x, y] for x, y in part],  # ours, exact: read back while the points stay put
                }
            )
    return {
        "version": LABELME_VERSION,
        "flags": {},
        "shapes": shapes,
        "imagePath": image_relpath,
        "imageData": None,
        "imageHeight": view.height,
        "imageWidth": view.width,
    }


@dataclass(frozen=True)
class LabelmeShape:
    label: str
    points: Part
    group_id: int | None
    field: str
    attributes: ReadAttributes


@dataclass(frozen=True)
class LabelmeFile:
    path: Path
    image_path: Path | None
    image_data: str | None
    width: int
    height: int
    shapes: list[LabelmeShape]


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def read_labelme(path: Path, problems: Problems) -> LabelmeFile | None:
    """Read and check one LabelMe file; every problem is added with the file and the field."""
    where = str(path)
    doc = read_json(path, problems)
    if doc is None:
        return None
    if not isinstance(doc, dict):
        problems.add(where, "must be a JSON object")
        return None
    ok = True
    for key in ("imageHeight", "imageWidth"):
        value = doc.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
            problems.add(f"{where}: {key}", f"must be a positive integer, got {value!r}")
            ok = False
    if not isinstance(doc.get("shapes"), list):
        problems.add(f"{where}: shapes", "must be a list")
        return None
    image_path = doc.get("imagePath")
    if image_path is not None and not isinstance(image_path, str):
        problems.add(f"{where}: imagePath", "must be a string")
        ok = False
    shapes: list[LabelmeShape] = []
    for i, shape in enumerate(doc["shapes"]):
        field = f"{where}: shapes[{i}]"
        if not isinstance(shape, dict) or not isinstance(shape.get("label"), str):
            problems.add(field, "needs a string 'label'")
            ok = False
            continue
        kind = shape.get("shape_type") or "polygon"
        if kind not in SUPPORTED_SHAPES:
            problems.add(f"{field}.shape_type", f"{kind!r} is not supported (only {', '.join(SUPPORTED_SHAPES)})")
            ok = False
            continue
        raw = shape.get("points")
        if not isinstance(raw, list) or not all(
            isinstance(p, list) and len(p) == 2 and _number(p[0]) and _number(p[1]) for p in raw
        ):
            problems.add(f"{field}.points", "must be a list of [x, y] number pairs")
            ok = False
            continue
        points = [(float(x), float(y)) for x, y in raw]
        inset = shape.get(OFFSET_KEY, INSET_PX)
        if not _number(inset) or not 0 <= inset <= 1:
            problems.add(f"{field}.{OFFSET_KEY}", f"must be a number of pixels in [0, 1], got {inset!r}")
            ok = False
            continue
        if kind == "rectangle":
            if len(points) != 2:
                problems.add(f"{field}.points", "a rectangle has 2 points")
                ok = False
                continue
            points = rectangle_from_labelme(points[0], points[1])
        else:
            # labelme's pixel convention → ours
            points = exact_points(shape, points) or from_labelme(points, float(inset))
        group = shape.get("group_id")
        if group is not None and (isinstance(group, bool) or not isinstance(group, int)):
            problems.add(f"{field}.group_id", "must be an integer or null")
            ok = False
            continue
        shapes.append(LabelmeShape(shape["label"], points, group, field, read_attributes(shape, field, problems)))
    if not ok:
        return None
    base = path.parent / image_path if image_path else None
    return LabelmeFile(path, base, doc.get("imageData"), doc["imageWidth"], doc["imageHeight"], shapes)


def grouped(shapes: list[LabelmeShape]) -> list[tuple[str, int | None, list[LabelmeShape]]]:
    """Shapes of one instance (same label and group_id) together; ungrouped shapes stay alone, in order."""
    groups: dict[tuple[str, int], list[LabelmeShape]] = {}
    out: list[tuple[str, int | None, list[LabelmeShape]]] = []
    for shape in shapes:
        if shape.group_id is None:
            out.append((shape.label, None, [shape]))
            continue
        key = (shape.label, shape.group_id)
        if key not in groups:
            groups[key] = []
            out.append((shape.label, shape.group_id, groups[key]))
        groups[key].append(shape)
    return out
