"""Seeded pick trials in the simulated cell with ground-truth grasps: the figures of issue 18's closing note.

- two-finger: a single upright product (a catalogue box across its narrow side, or a cylinder) at a random position
  and yaw in the cluttered tote, grasped top-down at its centre;
- suction: a single product, the cup on an upright box's top face centre, within 5 mm of that face's long edge, or
  on the top line of a lying cylinder's wall.

A try succeeds when the product is lifted 100 mm and still held after 1 s. The grasp comes from the true pose (no
perception); the suction point is aimed with a small seeded error (``aim_sigma_mm``), as calibration leaves a real
one. ``python -m robot.sim_trials [--tries N]`` prints every rate and the attempts per second.

Units: millimetres, radians, seconds; poses ``T_world_*`` in the cell's world frame (the cluttered tote's floor).
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from capture.hardware import ArmError
from robot.reach import CUP_TURNS_DEG
from robot.sim_cell import SimCell
from robot.sim_model import GRIPPER_PALM_MM, TIMESTEP_S, SimCellLayout, SimProduct
from synth.products import SPECS

log = logging.getLogger(__name__)

LIFT_MM = 100.0
HOLD_S = 1.0
# the lift counts when the product rose this much of LIFT_MM (a held object sags a little in soft contacts)
LIFTED_FRACTION = 0.9
GRIP_MARGIN_MM = 10.0  # a product is grippable across what the stroke opens less this (5 mm each side)
PALM_CLEARANCE_MM = 10.0  # a top-down grasp keeps the product's top this far below the gripper's palm


def _rz(a: float) -> NDArray[np.float64]:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _pose(R: NDArray[np.float64], p: NDArray[np.float64] | tuple[float, float, float]) -> NDArray[np.float64]:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _catalogue(shape: str, fits: Callable[[dict[str, float]], bool]) -> list[tuple[str, dict[str, float]]]:
    out = []
    for brand, kind, size in SPECS:
        if kind != shape:
            continue
        s = (
            dict(zip(("width", "depth", "height"), size, strict=True))
            if kind == "box"
            else {"radius": size[0], "height": size[1]}
        )
        if fits(s):
            out.append((brand.lower(), {k: float(v) for k, v in s.items()}))
    return out


def grippable(shape: str, stroke_mm: float) -> list[tuple[str, dict[str, float]]]:
    """The catalogue's products of ``shape`` a gripper of ``stroke_mm`` takes across, upright and top-down: a box's
    narrow side (its depth), a cylinder's diameter, at most ``stroke_mm - GRIP_MARGIN_MM``."""
    limit = stroke_mm - GRIP_MARGIN_MM
    if shape == "box":
        return _catalogue("box", lambda s: s["depth"] <= limit)
    return _catalogue("cylinder", lambda s: 2 * s["radius"] <= limit)


# what the default cell's gripper (a 2F-140: every demo product) takes across
GRIPPABLE_BOXES = grippable("box", SimCellLayout().gripper.stroke_mm)
GRIPPABLE_CYLINDERS = grippable("cylinder", SimCellLayout().gripper.stroke_mm)
BOXES = _catalogue("box", lambda s: True)
CYLINDERS = _catalogue("cylinder", lambda s: True)


def place_single(
    rng: np.random.Generator, shape: str, size: dict[str, float], *, lying: bool = False, clearance_mm: float = 60.0
) -> NDArray[np.float64]:
    """``T_world_obj`` of one product resting in the default cluttered tote (400 × 300 mm) at a random yaw and
    position, ``clearance_mm`` of its footprint's bounding circle from the walls (room for the open fingers)."""
    yaw = float(rng.uniform(-math.pi, math.pi))
    if shape == "box":
        half, reach = size["height"] / 2, math.hypot(size["width"], size["depth"]) / 2
        R = _rz(yaw)
    elif lying:
        half, reach = size["radius"], math.hypot(size["height"], 2 * size["radius"]) / 2
        R = _rz(yaw) @ np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # axis along the yawed y
    else:
        half, reach = size["height"] / 2, size["radius"]
        R = _rz(yaw)
    x_room, y_room = max(0.0, 200.0 - reach - clearance_mm), max(0.0, 150.0 - reach - clearance_mm)
    return _pose(R, (float(rng.uniform(-x_room, x_room)), float(rng.uniform(-y_room, y_room)), half))


@dataclass(frozen=True)
class TrialResult:
    """One try: what was picked and how (``kind``), ``success``, how far the product rose (mm), the tool's own
    verdict at the end (the gripper's object detected / the suction's well attached), why it failed."""

    kind: str
    seed: int
    slug: str
    success: bool
    lifted_mm: float
    tool_says_held: bool
    reason: str | None = None


def _lift_and_hold(cell: SimCell, tool: str, T_grasp: NDArray[np.float64]) -> None:
    arm = cell.ur5 if tool == "gripper" else cell.ur3
    up = T_grasp.copy()
    up[2, 3] += LIFT_MM
    arm.move_linear(cell.flange_for(tool, up))
    cell.wait(HOLD_S)


def _outcome(cell: SimCell, kind: str, seed: int, p: SimProduct, tool: str, z0: float) -> TrialResult:
    lifted = float(cell.object_poses()[p.instance][2, 3] - z0)
    held = p.instance in cell.held_by(tool)
    says = cell.gripper.object_detected if tool == "gripper" else cell.suction.well_attached
    ok = held and lifted >= LIFTED_FRACTION * LIFT_MM
    reason = None if ok else ("dropped" if lifted < LIFTED_FRACTION * LIFT_MM else "not held")
    return TrialResult(kind, seed, p.slug, ok, lifted, says, reason)


def two_finger_trial(cell: SimCell, seed: int, shape: str) -> TrialResult:
    """A top-down two-finger pick of one upright ``shape`` ("box" or "cylinder") in ``cell`` (reset here), from the
    products the cell's gripper takes across (:func:`grippable`). The pads close at the product's centre, or higher
    where a tall product would reach the palm."""
    rng = np.random.default_rng([seed, 2])
    choices = grippable(shape, cell.layout.gripper.stroke_mm)
    slug, size = choices[int(rng.integers(len(choices)))]
    p = SimProduct(1, slug, shape, size, place_single(rng, shape, size))
    cell.reset([p])
    T_obj = cell.object_poses()[1]
    # the TCP may sit at most this far below the product's top before the palm meets it
    below_top = cell.layout.gripper_tcp_mm - GRIPPER_PALM_MM - PALM_CLEARANCE_MM
    centre = T_obj[:3, 3].copy()
    centre[2] = max(centre[2], centre[2] + size["height"] / 2 - below_top)
    # close across the box's narrow side (its y, the depth); any yaw for a cylinder
    y = T_obj[:3, 1].copy() if shape == "box" else _rz(float(rng.uniform(-math.pi, math.pi)))[:, 0]
    y[2] = 0.0
    y /= np.linalg.norm(y)
    z = np.array([0.0, 0.0, -1.0])
    T_grasp = _pose(np.stack([np.cross(y, z), y, z], axis=1), centre)
    kind = f"two-finger {shape}"
    cell.gripper.activate()
    cell.gripper.open()
    try:
        for flip in (0.0, math.pi):  # the pads are symmetric: the half turn is the same grasp
            T = T_grasp @ _pose(_rz(flip), (0.0, 0.0, 0.0))
            above = T.copy()
            above[2, 3] += LIFT_MM
            twin = cell.ur5.twin()  # the way down tried first: the arm's links may meet the tote on one of them
            try:
                twin.move_pose(cell.flange_for("gripper", above))
                twin.move_linear(cell.flange_for("gripper", T))
            except ArmError:
                if flip:
                    raise
                continue
            T_grasp = T
            break
        cell.ur5.move_pose(cell.flange_for("gripper", above))
        cell.ur5.move_linear(cell.flange_for("gripper", T_grasp))
        cell.gripper.close()
        _lift_and_hold(cell, "gripper", T_grasp)
    except ArmError as e:
        return TrialResult(kind, seed, slug, False, 0.0, False, f"unreachable: {e}")
    return _outcome(cell, kind, seed, p, "gripper", float(T_obj[2, 3]))


def suction_lift(
    cell: SimCell, seed: int, where: str, aim_sigma_mm: float = 1.5, press_mm: float = 3.0
) -> tuple[SimProduct, float]:
    """One product placed in ``cell`` (reset here), sucked and lifted ``LIFT_MM`` and held ``HOLD_S``, the vacuum
    left on: ``where`` is "face" (an upright box's top face centre), "edge" (5 mm inside that face's long edge) or
    "cylinder" (the top line of a lying cylinder). Returns the product and its centre's height (mm) before the
    pick; :class:`ArmError` where the UR3 cannot reach it."""
    rng = np.random.default_rng([seed, 3])
    shape = "cylinder" if where == "cylinder" else "box"
    choices = CYLINDERS if shape == "cylinder" else BOXES
    slug, size = choices[int(rng.integers(len(choices)))]
    p = SimProduct(1, slug, shape, size, place_single(rng, shape, size, lying=shape == "cylinder"))
    cell.reset([p])
    T_obj = cell.object_poses()[1]
    top = T_obj[:3, 3] + np.array([0.0, 0.0, size["radius"] if shape == "cylinder" else size["height"] / 2])
    if where == "edge":
        top = top + T_obj[:3, 1] * (size["depth"] / 2 - 5.0)
    aim = top + np.append(rng.normal(0.0, aim_sigma_mm, 2), 0.0)
    T_cup = _pose(np.diag([1.0, -1.0, -1.0]), aim)  # the cup's axis straight down
    above, pressed = T_cup.copy(), T_cup.copy()
    above[2, 3] += LIFT_MM
    pressed[2, 3] -= press_mm
    cell.suction.expect(slug)
    for turn in CUP_TURNS_DEG:  # the way down tried first: the UR3's upper arm may meet the tote's wall
        R = _pose(_rz(math.radians(turn)), (0.0, 0.0, 0.0))
        twin = cell.ur3.twin()
        try:
            twin.move_pose(cell.flange_for("suction", above @ R))
            twin.move_linear(cell.flange_for("suction", pressed @ R))
        except ArmError:
            if turn == CUP_TURNS_DEG[-1]:
                raise
            continue
        T_cup, above, pressed = T_cup @ R, above @ R, pressed @ R
        break
    cell.ur3.move_pose(cell.flange_for("suction", above))
    cell.suction.vacuum_on()
    cell.ur3.move_linear(cell.flange_for("suction", pressed))
    cell.wait(0.1)
    _lift_and_hold(cell, "suction", T_cup)
    return p, float(T_obj[2, 3])


def suction_trial(
    cell: SimCell, seed: int, where: str, aim_sigma_mm: float = 1.5, press_mm: float = 3.0
) -> TrialResult:
    """A suction pick of one product in ``cell`` (:func:`suction_lift`), judged by the physics, the vacuum then
    off."""
    kind = f"suction {where}"
    try:
        p, z0 = suction_lift(cell, seed, where, aim_sigma_mm, press_mm)
    except ArmError as e:  # raised after the reset: the cell holds the product
        return TrialResult(kind, seed, cell.products[1].slug, False, 0.0, False, f"unreachable: {e}")
    result = _outcome(cell, kind, seed, p, "suction", z0)
    cell.suction.vacuum_off()
    return result


KINDS: dict[str, Callable[[SimCell, int], TrialResult]] = {
    "two-finger box": lambda c, s: two_finger_trial(c, s, "box"),
    "two-finger cylinder": lambda c, s: two_finger_trial(c, s, "cylinder"),
    "suction face centre": lambda c, s: suction_trial(c, s, "face"),
    "suction 5 mm from an edge": lambda c, s: suction_trial(c, s, "edge"),
    "suction cylinder wall": lambda c, s: suction_trial(c, s, "cylinder"),
}


@dataclass(frozen=True)
class TrialSummary:
    kind: str
    tries: int
    successes: int
    wall_s: float

    @property
    def rate(self) -> float:
        return self.successes / self.tries if self.tries else 0.0


def run_trials(
    tries: int = 100, kinds: tuple[str, ...] = tuple(KINDS), seed: int = 0, timestep_s: float = TIMESTEP_S
) -> list[TrialSummary]:
    """``tries`` seeded tries of each kind (seeds ``seed`` … ``seed + tries - 1``), one cell reused."""
    cell = SimCell(rng=np.random.default_rng(seed), timestep_s=timestep_s)
    out = []
    for kind in kinds:
        start, wins = time.perf_counter(), 0
        for k in range(tries):
            r = KINDS[kind](cell, seed + k)
            wins += r.success
            if not r.success:
                log.info("%s seed %d (%s): %s, lifted %.0f mm", kind, r.seed, r.slug, r.reason, r.lifted_mm)
        out.append(TrialSummary(kind, tries, wins, time.perf_counter() - start))
    return out


def main(argv: list[str] | None = None) -> None:
    """``python -m robot.sim_trials [--tries N] [--timestep S]``: one line per figure, ``name: value unit``."""
    parser = argparse.ArgumentParser(prog="python -m robot.sim_trials", description=__doc__.split("\n")[0])
    parser.add_argument("--tries", type=int, default=100, help="tries of each kind (default 100)")
    parser.add_argument("--timestep", type=float, default=TIMESTEP_S, help=f"physics step, s (default {TIMESTEP_S})")
    args = parser.parse_args(argv)
    if args.tries < 1:
        parser.error("--tries: at least 1")
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    out = sys.stdout
    out.write(f"cores: {os.cpu_count()} (load average {os.getloadavg()[0]:.1f})\n")
    summaries = run_trials(args.tries, timestep_s=args.timestep)
    for s in summaries:
        out.write(f"{s.kind} success: {100 * s.rate:.0f} % ({s.successes}/{s.tries})\n")
        out.write(f"{s.kind} attempt: {1000 * s.wall_s / s.tries:.0f} ms\n")
    total = sum(s.tries for s in summaries)
    wall = sum(s.wall_s for s in summaries)
    out.write(f"simulated pick attempts (timestep {1000 * args.timestep:g} ms): {total / wall:.1f} attempts/s\n")


if __name__ == "__main__":
    main()
