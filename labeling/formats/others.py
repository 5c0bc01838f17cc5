"""Semantic masks (the paper's training maps), YOLO segmentation and CVAT XML 1.1 (BOP: ``bop.py``)."""

from __future__ import annotations

import io
import json
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np
from PIL import Image

from labeling.formats.attributes import READING_DEG, READING_GUESSED, VISIBLE_FRACTION, label_attributes
from labeling.formats.model import Category, ExportLabel, ExportView
from labeling.masks import polygon_mask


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


YOLO_ROLES = ("train", "val", "test")


def _yaml_paths(paths: list[str]) -> str:
    """One folder as a plain YAML string, several as a flow list (ultralytics takes both)."""
    return json.dumps(paths[0] if len(paths) == 1 else paths)


def yolo_data_yamls(categories: list[Category], splits: dict[str, int]) -> dict[str, bytes]:
    """ultralytics data YAMLs for the splits (name → number of views), keyed by file name.

    There is no ``path`` key: ultralytics then resolves ``images/<split>`` against the YAML's own folder, from any
    working directory (a relative ``path`` would resolve against the caller's). Splits named ``train``/``val``/
    ``test`` fill those keys of ``data.yaml``; k-fold splits ``foldK_train``/``foldK_val`` get ``data_foldK.yaml``
    each (and ``data.yaml`` is fold 0). Without a ``train`` split every split trains; without a ``val`` split the
    ``test`` split, else the training splits, validate (ultralytics refuses a YAML without both). Empty splits
    are left out (ultralytics refuses a missing folder).
    """
    groups: dict[str, dict[str, list[str]]] = {}
    for name, count in splits.items():
        if not count:
            continue
        prefix, _, role = name.rpartition("_")
        if role not in YOLO_ROLES:
            prefix, role = ("", name) if name in YOLO_ROLES else ("", "")
        groups.setdefault(prefix, {}).setdefault(role, []).append(f"images/{name}")
    files: dict[str, bytes] = {}
    for prefix, roles in groups.items():
        train = roles.get("train") or roles.get("") or roles.get("val") or roles.get("test") or []
        val = roles.get("val") or roles.get("test") or train
        lines = [f"train: {_yaml_paths(train)}", f"val: {_yaml_paths(val)}"]
        if roles.get("test"):
            lines.append(f"test: {_yaml_paths(roles['test'])}")
        lines.append("names:")
        lines += [f"  {i}: {json.dumps(c.name)}" for i, c in enumerate(categories)]
        files[f"data_{prefix}.yaml" if prefix else "data.yaml"] = ("\n".join(lines) + "\n").encode()
    if "data.yaml" not in files and files:
        files["data.yaml"] = files[sorted(files)[0]]
    return files


# CVAT's own values for a shape's ``source``; ours map onto them (a pre-label a person accepted is semi-automatic)
CVAT_SOURCES = {"manual": "manual", "prelabel": "semi-auto", "synthetic": "auto", "imported": "file"}
_CVAT_INSTANCE = (
    "<attribute><name>instance</name><mutable>False</mutable><input_type>number</input_type>"
    "<default_value>0</default_value><values>0;2147483647;1</values></attribute>"
)


def _cvat_text_attribute(name: str) -> str:
    # text, not number: CVAT's number attributes step in integers, and an angle of 45.0000001° must stay exact
    return (
        f"<attribute><name>{name}</name><mutable>False</mutable><input_type>text</input_type>"
        "<default_value></default_value><values></values></attribute>"
    )


def _cvat_attributes(kind: str) -> list[str]:
    """The attributes a label of ``kind`` declares: CVAT drops the ones a label does not declare."""
    out = [_CVAT_INSTANCE]
    if kind == "brandname":
        out += [_cvat_text_attribute(READING_DEG), _cvat_text_attribute(READING_GUESSED)]
    return [*out, _cvat_text_attribute(VISIBLE_FRACTION)]


def _cvat_values(label: ExportLabel) -> str:
    values = {"instance": str(label.instance)}
    for key, value in label_attributes(label).items():
        if key != VISIBLE_FRACTION and label.kind != "brandname":
            continue  # only brand names declare a reading direction
        values[key] = ("true" if value else "false") if isinstance(value, bool) else repr(value)
    return "".join(f"<attribute name={quoteattr(k)}>{_esc(v)}</attribute>" for k, v in values.items())


def cvat_xml(views: list[ExportView], categories: list[Category], name: str) -> bytes:
    """CVAT for images 1.1: one <image> per view, one <polygon> per part; parts of a label share group_id.

    Image names are relative to the ``images/`` folder beside the XML (datumaro's and CVAT's layout). Every label
    declares ``instance`` and ``textpnp:visible_fraction``, brand names also their reading direction
    (``textpnp:reading_deg``, degrees counter-clockwise from +x with y up, and ``textpnp:reading_guessed``).
    """
    out = ['<?xml version="1.0" encoding="utf-8"?>', "<annotations>", "  <version>1.1</version>", "  <meta><task>"]
    out.append(f"    <name>{_esc(name)}</name><size>{len(views)}</size><mode>annotation</mode>")
    out.append("    <labels>")
    for c in categories:
        out.append(
            f"      <label><name>{_esc(c.name)}</name><type>polygon</type>"
            f"<attributes>{''.join(_cvat_attributes(c.kind))}</attributes></label>"
        )
    out.append("    </labels>")
    out.append("  </task></meta>")
    group = 0
    for i, view in enumerate(views):
        out.append(
            f"  <image id={quoteattr(str(i))} name={quoteattr(view.image_name)} "
            f'width="{view.width}" height="{view.height}">'
        )
        for label in view.labels:
            name_attr = quoteattr(f"{label.kind}/{label.product}" if label.product else label.kind)
            group += 1
            source = quoteattr(CVAT_SOURCES.get(label.source, "manual"))
            for part in label.parts:
                points = ";".join(f"{x:.3f},{y:.3f}" for x, y in part)
                out.append(
                    f'    <polygon label={name_attr} source={source} occluded="0" '
                    f'points="{points}" z_order="0" group_id="{group}">{_cvat_values(label)}</polygon>'
                )
        out.append("  </image>")
    out.append("</annotations>")
    return ("\n".join(out) + "\n").encode()


def _esc(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
