"""The cell description file written (the format is :mod:`robot.cell_file`'s): a description's TOML text, and a
file written atomically.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

from robot.cell_spec import CellDescription, Pose

FORMAT_VERSION = 1


def _v(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, Pose):
        return f"{{ xyz = {_v(value.xyz_mm)}, rpy = {_v(value.rpy_deg)} }}"
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_v(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r}")


def _section(header: str, record: Any, out: list[str]) -> None:
    """``[header]`` with a record's plain fields, then its records (``Motion``, ``Intrinsics``) as sub-tables."""
    out += ["", header]
    nested = []
    for f in fields(record):
        value = getattr(record, f.name)
        if is_dataclass(value) and not isinstance(value, Pose):
            nested.append((f.name, value))
        elif value is not None:  # None: the key left out (TOML has no null)
            out.append(f"{f.name} = {_v(value)}")
    for name, value in nested:
        _section(f"{header[:-1]}.{name}]", value, out)


def dump_cell(desc: CellDescription) -> str:
    """The TOML text of a cell description; ``parse_cell(tomllib.loads(dump_cell(d))) == d``."""
    out = [f"# textpnp cell description (docs/robot-cell.md): {desc.name}", f"version = {FORMAT_VERSION}"]
    out.append(f"name = {_v(desc.name)}")
    out.append(f"table_top_z_mm = {_v(desc.table_top_z_mm)}")
    for role, arm in desc.arms.items():
        _section(f"[arms.{role}]", arm, out)
    _section("[camera]", desc.camera, out)
    if desc.uncluttered_camera is not None:
        _section("[uncluttered_camera]", desc.uncluttered_camera, out)
    for role, tote in desc.totes.items():
        _section(f"[totes.{role}]", tote, out)
    _section("[shelf]", desc.shelf, out)
    _section("[tools.gripper]", desc.tools.gripper, out)
    _section("[tools.suction]", desc.tools.suction, out)
    return "\n".join(out) + "\n"


def save_cell(desc: CellDescription, path: str | Path) -> None:
    """Write a cell description file: :func:`dump_cell`'s text, by :func:`save_cell_text`."""
    save_cell_text(dump_cell(desc), path)


def save_cell_text(text: str, path: str | Path) -> None:
    """Write a cell file's text (to a temporary name first, then renamed: a failed write leaves the old one)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as out:
            out.write(text)
        umask = os.umask(0)
        os.umask(umask)
        Path(tmp).chmod(0o666 & ~umask)  # mkstemp makes it private; a cell file is an ordinary file
        Path(tmp).replace(path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
