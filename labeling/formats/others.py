"""Semantic masks (the paper's training maps), BOP scene files, YOLO segmentation and CVAT XML 1.1."""

from __future__ import annotations

import io
import json
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np
from PIL import Image

from labeling.formats.model import Category, ExportView
from labeling.masks import polygon_mask, polygon_rle, rle_area, rle_bbox


def png(array: np.ndarray[Any, Any]) -> bytes:
    out = io.BytesIO()
    Image.fromarray(array).save(out, format="PNG")
    return out.getvalue()


def semantic_maps(view: ExportView, products: list[str]) -> dict[str, bytes]:
    """The 21-class brand-name map (product index 1..N, background 0), the 2-class object map and one mask per
    label, as PNGs keyed by path inside the export."""
    brand = np.zeros((view.height, view.width), dtype=np.uint8)
    obj = np.zeros((view.height, view.width), dtype=np.uint8)
    files: dict[str, bytes] = {}
    for label in view.labels:
        mask = polygon_mask(label.parts, view.width, view.height)
        if label.kind == "brandname" and label.product in products:
            brand[mask] = products.index(label.product) + 1
        elif label.kind == "object":
            obj[mask] = 1
        files[f"masks/instances/{view.stem}/{label.id}_{label.kind}.png"] = png(mask.astype(np.uint8) * 255)
    files[f"masks/brandname/{view.stem}.png"] = png(brand)
    files[f"masks/object/{view.stem}.png"] = png(obj)
    return files


def mask_classes(products: list[str]) -> bytes:
    doc = {
        "brandname": {"0": "background", **{str(i + 1): p for i, p in enumerate(products)}},
        "object": {"0": "background", "1": "object"},
    }
    return json.dumps(doc, indent=2).encode()


def yolo_lines(view: ExportView, categories: list[Category]) -> str:
    """One line per polygon part: ``class x1 y1 x2 y2 …`` normalised to [0, 1]; a class is the category's
    0-based position in ``categories`` (YOLO needs contiguous classes; category ids have gaps)."""
    index = {(c.kind, c.product): i for i, c in enumerate(categories)}
    lines = []
    for label in view.labels:
        for part in label.parts:
            coords = " ".join(f"{x / view.width:.6f} {y / view.height:.6f}" for x, y in part)
            lines.append(f"{index[(label.kind, label.product)]} {coords}")
    return "\n".join(lines) + ("\n" if lines else "")


def yolo_data_yaml(categories: list[Category], splits: dict[str, str]) -> bytes:
    lines = ["path: .", *(f"{name}: {listing}" for name, listing in splits.items()), "names:"]
    lines += [f"  {i}: {json.dumps(c.name)}" for i, c in enumerate(categories)]
    return ("\n".join(lines) + "\n").encode()


_CVAT_INSTANCE = (
    "<attribute><name>instance</name><mutable>False</mutable><input_type>number</input_type>"
    "<default_value>0</default_value><values>0;2147483647;1</values></attribute>"
)
_CVAT_READING = (
    "<attribute><name>reading_deg</name><mutable>False</mutable><input_type>text</input_type>"
    "<default_value></default_value><values></values></attribute>"
)


def cvat_xml(views: list[ExportView], categories: list[Category], name: str) -> bytes:
    """CVAT for images 1.1: one <image> per view, one <polygon> per part; parts of a label share group_id."""
    out = ['<?xml version="1.0" encoding="utf-8"?>', "<annotations>", "  <version>1.1</version>", "  <meta><task>"]
    out.append(f"    <name>{_esc(name)}</name><size>{len(views)}</size><mode>annotation</mode>")
    out.append("    <labels>")
    for c in categories:
        # CVAT drops attributes a label does not declare: instance for every label, the reading direction
        # (degrees, counter-clockwise from +x, y up) for brand names
        attributes = [_CVAT_INSTANCE, *([_CVAT_READING] if c.kind == "brandname" else [])]
        out.append(
            f"      <label><name>{_esc(c.name)}</name><type>polygon</type>"
            f"<attributes>{''.join(attributes)}</attributes></label>"
        )
    out.append("    </labels>")
    out.append("  </task></meta>")
    group = 0
    for i, view in enumerate(views):
        out.append(
            f"  <image id={quoteattr(str(i))} name={quoteattr(view.image_path)} "
            f'width="{view.width}" height="{view.height}">'
        )
        for label in view.labels:
            name_attr = quoteattr(f"{label.kind}/{label.product}" if label.product else label.kind)
            group += 1
            reading = (
                f'<attribute name="reading_deg">{label.reading_deg!r}</attribute>'
                if label.kind == "brandname" and label.reading_deg is not None
                else ""
            )
            for part in label.parts:
                points = ";".join(f"{x:.2f},{y:.2f}" for x, y in part)
                out.append(
                    f'    <polygon label={name_attr} source={quoteattr(label.source)} occluded="0" '
                    f'points="{points}" z_order="0" group_id="{group}">'
                    f'<attribute name="instance">{label.instance}</attribute>{reading}</polygon>'
                )
        out.append("  </image>")
    out.append("</annotations>")
    return ("\n".join(out) + "\n").encode()


def _esc(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _inverse(T: list[list[float]]) -> np.ndarray[Any, Any]:
    m = np.asarray(T, dtype=np.float64)
    inv = np.eye(4)
    inv[:3, :3] = m[:3, :3].T
    inv[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return inv


def bop_scene(views: list[ExportView], products: list[str]) -> dict[str, bytes]:
    """BOP ``scene_camera.json``, ``scene_gt.json`` and ``scene_gt_info.json`` for the views of one scene.

    ``obj_id`` is the product's 1-based catalog index. Poses appear where both ``T_world_cam`` and the object's
    ``T_world_obj`` are known. ``visib_fract`` is the object label's visible fraction where known (the synthetic
    generator records it), and the visible pixel count and box come from the object label's mask.
    """
    camera: dict[str, Any] = {}
    gt: dict[str, Any] = {}
    info: dict[str, Any] = {}
    for view in views:
        key = str(view.index)
        entry: dict[str, Any] = {
            "cam_K": [view.fx, 0.0, view.cx, 0.0, view.fy, view.cy, 0.0, 0.0, 1.0],
            "depth_scale": 1.0,
        }
        T_cam_world = _inverse(view.T_world_cam) if view.T_world_cam else None
        if T_cam_world is not None:
            entry["cam_R_w2c"] = T_cam_world[:3, :3].reshape(-1).tolist()
            entry["cam_t_w2c"] = T_cam_world[:3, 3].tolist()
        camera[key] = entry
        objects = []
        infos = []
        for obj in view.objects:
            pose: dict[str, Any] = {"obj_id": products.index(obj.product) + 1 if obj.product in products else 0}
            if T_cam_world is not None and obj.T_world_obj is not None:
                T_m2c = T_cam_world @ np.asarray(obj.T_world_obj, dtype=np.float64)
                pose["cam_R_m2c"] = T_m2c[:3, :3].reshape(-1).tolist()
                pose["cam_t_m2c"] = T_m2c[:3, 3].tolist()
            objects.append(pose)
            label = next((lb for lb in view.labels if lb.kind == "object" and lb.instance == obj.instance), None)
            if label is None:
                infos.append({"bbox_visib": [-1, -1, -1, -1], "px_count_visib": 0, "visib_fract": 0.0})
                continue
            rle = polygon_rle(label.parts, view.width, view.height)
            infos.append(
                {
                    "bbox_visib": [int(v) for v in rle_bbox(rle)],
                    "px_count_visib": rle_area(rle),
                    "visib_fract": label.visible_fraction if label.visible_fraction is not None else None,
                }
            )
        gt[key] = objects
        info[key] = infos
    return {
        "scene_camera.json": json.dumps(camera, indent=1).encode(),
        "scene_gt.json": json.dumps(gt, indent=1).encode(),
        "scene_gt_info.json": json.dumps(info, indent=1).encode(),
    }
