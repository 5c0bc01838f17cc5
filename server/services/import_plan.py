"""The checking half of an import: every LabelMe or COCO file read and checked, every problem collected with its
file and field, and what would be written planned, without a database transaction or an image kept in memory."""

from __future__ import annotations

import base64
import binascii
import json
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path, PurePosixPath

from labeling.formats.attributes import ReadAttributes
from labeling.formats.coco import read_coco
from labeling.formats.labelme import grouped, read_labelme
from labeling.formats.mapping import LabelMapping, Target
from labeling.formats.problems import Problems
from labeling.geometry import GeometryError, Parts, validate_polygon
from server.images import ImageError, decode_colour
from server.schemas.names import check_name
from server.settings import get_settings


@dataclass
class PlannedLabel:
    target: Target
    instance: int
    parts: Parts
    attributes: ReadAttributes


@dataclass
class PlannedView:
    """A view to import; its image is read again when it is written (``load``), so that an import holds one
    image in memory at a time, not all of them."""

    scene: str
    index: int
    load: Callable[[], bytes]
    width: int
    height: int
    labels: list[PlannedLabel]


@dataclass
class ImportSummary:
    dry_run: bool
    views: int = 0
    skipped_views: int = 0
    labels: Counter[str] = field(default_factory=Counter)
    skipped_labels: Counter[str] = field(default_factory=Counter)
    clipped_vertices: int = 0
    skipped_files: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        verb = "would import" if self.dry_run else "imported"
        kinds = ", ".join(f"{n} {k}" for k, n in sorted(self.labels.items())) or "no labels"
        out = [f"{verb} {self.views} view(s) with {kinds}; {self.skipped_views} view(s) already there"]
        if self.skipped_labels:
            out.append(
                "skipped by the mapping: " + ", ".join(f"{n} × {k!r}" for k, n in sorted(self.skipped_labels.items()))
            )
        if self.clipped_vertices:
            out.append(
                f"clipped {self.clipped_vertices} vertex(es) lying within {BORDER_TOLERANCE_PX:g} px outside the "
                "image to its border"
            )
        if self.skipped_files:
            shown = ", ".join(self.skipped_files[:5]) + (" …" if len(self.skipped_files) > 5 else "")
            out.append(f"ignored {len(self.skipped_files)} JSON file(s) of another kind: {shown}")
        return out


BORDER_TOLERANCE_PX = 2.0
"""Vertices this close outside the image are clipped to its border, not refused: real tools write them (labelme's
own examples hold y = 375.385 on a 375-pixel-high image)."""


def _json_keys(path: Path) -> set[str] | None:
    """The top-level keys of a JSON object file, or None when it is not one (then the reader reports why)."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):  # JSONDecodeError is a ValueError
        return None
    return set(doc) if isinstance(doc, dict) else None


def _of_kind(files: list[Path], needed: set[str], root: Path, summary: ImportSummary) -> list[Path]:
    """The files that are JSON objects with the ``needed`` keys; JSON objects without them (an export's
    ``export.json``, a tool's settings) are noted and ignored, and unreadable files are kept for the reader to
    report."""
    keep = []
    for path in files:
        keys = _json_keys(path)
        if keys is not None and not needed <= keys:
            summary.skipped_files.append(str(path.relative_to(root)) if path.is_relative_to(root) else str(path))
            continue
        keep.append(path)
    return keep


def _clip_to_border(raw: Parts, width: int, height: int, summary: ImportSummary) -> Parts:
    """``raw`` with vertices within ``BORDER_TOLERANCE_PX`` outside the image moved onto its border (counted in
    ``summary``); vertices further out are left for the polygon check to refuse."""
    tol = BORDER_TOLERANCE_PX
    out: Parts = []
    for part in raw:
        points = []
        for x, y in part:
            cx = min(max(x, 0.0), float(width)) if -tol <= x <= width + tol else x
            cy = min(max(y, 0.0), float(height)) if -tol <= y <= height + tol else y
            summary.clipped_vertices += (cx, cy) != (x, y)
            points.append((cx, cy))
        out.append(points)
    return out


def _inside(file: Path, base: Path, where: str, problems: Problems) -> bool:
    """Whether ``file`` (after links) lies inside ``base``: an annotation may not read files from elsewhere."""
    if file.resolve().is_relative_to(base.resolve()):
        return True
    problems.add(where, f"{file} lies outside the imported folder {base}")
    return False


def _scene_name(name: str, where: str, problems: Problems) -> str | None:
    try:
        return check_name(name)
    except ValueError as exc:
        problems.add(where, f"scene name {name!r}: {exc}")
        return None


def _checked_target(
    mapping: LabelMapping, label: str, products: set[str], where: str, problems: Problems, summary: ImportSummary
) -> Target | bool | None:
    """The label's target; None when skipped by the mapping; False after reporting a problem."""
    try:
        target = mapping.resolve(label)
    except KeyError:
        problems.add(where, f"unknown label {label!r}: map it with --mapping FILE or name it kind/product")
        return False
    if target is None:
        summary.skipped_labels[label] += 1
        return None
    if target.product is not None and target.product not in products:
        problems.add(where, f"label {label!r} maps to unknown product {target.product!r}")
        return False
    return target


def _parts(raw: Parts, width: int, height: int, where: str, problems: Problems, summary: ImportSummary) -> Parts | None:
    limits = get_settings()
    limit = limits.max_polygon_vertices
    if sum(len(part) for part in raw) <= limit:  # a huge polygon is refused by the check, not walked here
        raw = _clip_to_border(raw, width, height, summary)
    try:
        return validate_polygon(
            [[list(p) for p in part] for part in raw],
            width,
            height,
            "points",
            limit,
            limits.max_label_parts,
        )
    except GeometryError as exc:
        problems.add(where, exc.message)
        return None


def _image(data: bytes, width: int, height: int, where: str, problems: Problems) -> bool:
    try:
        decoded = decode_colour(data, "image")
    except ImageError as exc:
        problems.add(where, exc.message)
        return False
    if (decoded.width, decoded.height) != (width, height):
        problems.add(where, f"image is {decoded.width} × {decoded.height} but the file says {width} × {height}")
        return False
    return True


def _inline_image(path: Path) -> bytes:
    """A LabelMe file's embedded image (``imageData``), decoded when its view is written."""
    return base64.b64decode(json.loads(path.read_text())["imageData"], validate=True)


def plan_labelme(
    root: Path, root_name: str, mapping: LabelMapping, products: set[str], problems: Problems, summary: ImportSummary
) -> list[PlannedView]:
    """One view per LabelMe file; files in a sub-folder form the scene named after it, the others one scene."""
    files = sorted(root.rglob("*.json")) if root.is_dir() else [root]
    folder = root if root.is_dir() else root.parent
    files = _of_kind(files, {"shapes"}, folder, summary) if root.is_dir() else files
    if not files:
        problems.add(str(root), "holds no LabelMe .json files")
    indices: Counter[str] = Counter()
    planned: list[PlannedView] = []
    for path in files:
        doc = read_labelme(path, problems)
        if doc is None:
            continue
        scene = _scene_name(root_name if path.parent == root else path.parent.name, str(path), problems)
        if scene is None:
            continue
        load: Callable[[], bytes]
        if doc.image_data:
            try:
                image = base64.b64decode(doc.image_data, validate=True)
            except (binascii.Error, ValueError):
                problems.add(f"{path}: imageData", "is not valid base64")
                continue
            load = partial(_inline_image, path)
        elif doc.image_path is not None and doc.image_path.is_file():
            if not _inside(doc.image_path, folder, f"{path}: imagePath", problems):
                continue
            image = doc.image_path.read_bytes()
            load = doc.image_path.read_bytes
        else:
            problems.add(f"{path}: imagePath", f"image {doc.image_path} not found (and no imageData)")
            continue
        if not _image(image, doc.width, doc.height, f"{path}: imageWidth/imageHeight", problems):
            continue
        labels: list[PlannedLabel] = []
        for label, group, shapes in grouped(doc.shapes):
            target = _checked_target(mapping, label, products, f"{shapes[0].field}.label", problems, summary)
            if not target:
                continue
            parts = [
                p
                for s in shapes
                if (p := _parts([s.points], doc.width, doc.height, f"{s.field}.points", problems, summary))
            ]
            if len(parts) == len(shapes) and isinstance(target, Target):
                labels.append(PlannedLabel(target, group or 0, [part[0] for part in parts], shapes[0].attributes))
        planned.append(PlannedView(scene, indices[scene], load, doc.width, doc.height, labels))
        indices[scene] += 1
    return planned


def coco_files(path: Path, summary: ImportSummary) -> list[Path]:
    """The COCO annotation files to import: ``path`` itself, or every JSON file under the folder with ``images``
    and ``annotations`` (a split export has one per split)."""
    if path.is_file():
        return [path]
    return _of_kind(sorted(path.rglob("*.json")), {"images", "annotations"}, path, summary)


def coco_root(path: Path) -> Path:
    """The folder a COCO import may read images from: the folder (or unpacked zip) imported; for a lone annotation
    file in an ``annotations/`` folder, the folder above it (COCO's own layout and our exports'), else its own."""
    if path.is_dir():
        return path
    return path.parent.parent if path.parent.name == "annotations" else path.parent


def _image_file(json_path: Path, file_name: str, images_dir: Path | None, root: Path) -> tuple[Path, Path] | None:
    """(image file, the folder it must stay in) for a COCO ``file_name``: under ``images_dir`` when given, else
    the first of the folders COCO files name images from — the JSON's own folder, ``images/`` beside it, and for a
    file in an ``annotations/`` folder ``images/`` beside that (COCO's releases, our exports) or the folder above
    (textpnp's exports before 2026-12) — of those inside ``root`` (``coco_root``): never a folder above the
    imported one."""
    if images_dir is not None:
        bases = [images_dir]
    else:
        bases = [json_path.parent, json_path.parent / "images"]
        if json_path.parent.name == "annotations":
            bases += [json_path.parent.parent / "images", json_path.parent.parent]
        bases = [b for b in bases if b.resolve().is_relative_to(root.resolve())]
    for base in bases:
        if (base / file_name).is_file():
            return base / file_name, base
    return None


def plan_coco(
    path: Path,
    images_dir: Path | None,
    mapping: LabelMapping,
    products: set[str],
    problems: Problems,
    summary: ImportSummary,
) -> list[PlannedView]:
    """The views of every COCO file of ``path`` (see ``coco_files``); a scene is the folder of an image's
    ``file_name`` (or the JSON file's name), its views numbered in the order of the files and their images."""
    files = coco_files(path, summary)
    if not files:
        problems.add(str(path), "holds no COCO .json file (with 'images' and 'annotations')")
    indices: Counter[str] = Counter()
    planned: list[PlannedView] = []
    for json_path in files:
        planned += _plan_coco_file(
            json_path, images_dir, coco_root(path), mapping, products, problems, summary, indices
        )
    return planned


def _plan_coco_file(
    json_path: Path,
    images_dir: Path | None,
    root: Path,
    mapping: LabelMapping,
    products: set[str],
    problems: Problems,
    summary: ImportSummary,
    indices: Counter[str],
) -> list[PlannedView]:
    doc = read_coco(json_path, problems)
    if doc is None:
        return []
    planned: dict[int, PlannedView] = {}
    for image in doc.images:
        where = f"{json_path}: images[id={image.id}].file_name"
        found = _image_file(json_path, image.file_name, images_dir, root)
        if found is None:
            looked = images_dir or json_path.parent
            problems.add(
                where, f"{image.file_name} not found under {looked}" + ("" if images_dir else " (nor images/)")
            )
            continue
        file, base = found
        if not _inside(file, base, where, problems):
            continue
        scene = _scene_name(PurePosixPath(image.file_name).parent.name or json_path.stem, where, problems)
        if scene is None:
            continue
        data = file.read_bytes()
        if not _image(data, image.width, image.height, f"{json_path}: images[id={image.id}]", problems):
            continue
        planned[image.id] = PlannedView(scene, indices[scene], file.read_bytes, image.width, image.height, [])
        indices[scene] += 1
    for n, ann in enumerate(doc.annotations):
        view = planned.get(ann.image_id)
        if view is None:
            continue
        target = _checked_target(mapping, ann.category, products, f"{ann.field}.category_id", problems, summary)
        if not target or not isinstance(target, Target):
            continue
        parts = _parts(ann.parts, view.width, view.height, f"{ann.field}.segmentation", problems, summary)
        if parts:
            instance = ann.instance if isinstance(ann.instance, int) else n + 1
            view.labels.append(PlannedLabel(target, instance, parts, ann.attributes))
    return list(planned.values())
