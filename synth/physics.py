"""Settling dropped objects in the tote with MuJoCo rigid-body physics (metres inside, millimetres outside)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

MM = 1000.0
DENSITY_KG_M3 = 300.0  # light packaging
SETTLE_S = 2.5
TIMESTEP_S = 0.002


@dataclass(frozen=True)
class Body:
    shape: str  # box | cylinder
    size_mm: dict[str, float]
    T_world_obj: NDArray[np.float64]  # initial pose, mm


def _quat(R: NDArray[np.float64]) -> NDArray[np.float64]:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.reshape(-1))
    return q


def _mjcf(bodies: list[Body], tote_mm: tuple[float, float, float], wall_mm: float = 8.0) -> str:
    length, width, height = (v / MM for v in tote_mm)
    w = wall_mm / MM
    geoms = [
        f'<geom type="box" size="{length / 2 + w} {width / 2 + w} {w / 2}" pos="0 0 {-w / 2}"/>',
        f'<geom type="box" size="{w / 2} {width / 2 + w} {height / 2}" pos="{length / 2 + w / 2} 0 {height / 2}"/>',
        f'<geom type="box" size="{w / 2} {width / 2 + w} {height / 2}" pos="{-length / 2 - w / 2} 0 {height / 2}"/>',
        f'<geom type="box" size="{length / 2} {w / 2} {height / 2}" pos="0 {width / 2 + w / 2} {height / 2}"/>',
        f'<geom type="box" size="{length / 2} {w / 2} {height / 2}" pos="0 {-width / 2 - w / 2} {height / 2}"/>',
    ]
    parts = []
    for i, body in enumerate(bodies):
        pos = body.T_world_obj[:3, 3] / MM
        quat = _quat(body.T_world_obj[:3, :3])
        s = body.size_mm
        if body.shape == "box":
            size = f"{s['width'] / 2 / MM} {s['depth'] / 2 / MM} {s['height'] / 2 / MM}"
        else:
            size = f"{s['radius'] / MM} {s['height'] / 2 / MM}"
        geom = f'<geom type="{body.shape}" size="{size}" density="{DENSITY_KG_M3}"/>'
        parts.append(
            f'<body name="o{i}" pos="{pos[0]} {pos[1]} {pos[2]}" quat="{quat[0]} {quat[1]} {quat[2]} {quat[3]}">'
            f"<freejoint/>{geom}</body>"
        )
    return (
        f'<mujoco><option timestep="{TIMESTEP_S}"/><default><geom friction="0.6 0.01 0.001" condim="3"/></default>'
        f"<worldbody>{''.join(geoms)}{''.join(parts)}</worldbody></mujoco>"
    )


def settle(
    bodies: list[Body], tote_mm: tuple[float, float, float], seconds: float = SETTLE_S
) -> list[NDArray[np.float64]]:
    """Drop the bodies from their initial poses and let them come to rest; returns their ``T_world_obj`` (mm).

    Deterministic: MuJoCo's stepping has no randomness, so the same start gives the same rest.
    """
    model = mujoco.MjModel.from_xml_string(_mjcf(bodies, tote_mm))
    data = mujoco.MjData(model)
    steps = int(seconds / TIMESTEP_S)
    for step in range(steps):
        mujoco.mj_step(model, data)
        if step > 200 and step % 50 == 0 and float(np.abs(data.qvel).max(initial=0.0)) < 1e-3:
            break
    out = []
    for i in range(len(bodies)):
        body = data.body(f"o{i}")
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, body.xquat)
        T = np.eye(4)
        T[:3, :3] = R.reshape(3, 3)
        T[:3, 3] = body.xpos * MM
        out.append(T)
    return out
