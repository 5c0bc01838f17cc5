"""The placement trials' outcome judges: where an object ended and whether its brand name faces out (the place
stage), and whether a tool held it from lift to release (the pick stages). Pure functions of the physics state —
the runner hands in the object's final pose and its per-tick held samples — so a trial's outcome never comes from
the planner's belief, and the judges are tested on hand-placed states.

The brand-name paper's metrics (Sec. VII-B): "Pick Succ.: The picking stage is success if the robot can grasp the
object without dropping it before placing it. Place Succ.: The placement stage is success if the object is put in
the designated bin with brandname facing outward."

Frames and units: millimetres and degrees; ``T_world_obj`` is the object's 4×4 pose in the cell's world frame
(:mod:`robot.cell_spec`: the cluttered tote's floor centre, z up), the object frame synth's product frame
(:class:`robot.grasps.ProductGeometry`); a bin's frame is :attr:`robot.cell_spec.BinSpec.pose` (origin at the centre
of its floor, x out of the opening, z up), a tote's :attr:`robot.cell_spec.BoxSpec.pose` (origin at its floor's
centre, z up). Times are seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from robot.brand_pose import check_pose
from robot.cell_spec import BinSpec, BoxSpec, CellDescription
from robot.grasps import ProductGeometry

MAX_BRAND_ANGLE_DEG = 45.0  # the trials issue: the brand face's normal within 45° of the bin's opening
# how far below a floor an object's lowest point may reach and still rest on it: MuJoCo's soft contacts let a
# resting body sink a millimetre or two, and a box lying on the board's front lip a few more
FLOOR_TOLERANCE_MM = 10.0
FLOOR = "floor"
# the names a place verdict gives the totes, by their role in CellDescription.totes
TOTE_PLACES = {"cluttered": "tote", "uncluttered": "uncluttered"}
_TOTE_WORDS = {"tote": "the cluttered tote", "uncluttered": "the uncluttered tote"}


@dataclass(frozen=True)
class PlaceVerdict:
    """Where an object ended and whether that is a successful place.

    ``where``: a shelf bin's name (``"A1"``), ``"tote"`` (the cluttered tote), ``"uncluttered"`` (the uncluttered
    tote) or ``"floor"`` (anywhere else: the table, the floor, hanging off a board); ``in_designated``: ``where`` is
    the designated bin; ``brand_angle_deg``: the angle (degrees, 0–180) between the brand face's outward normal and
    the designated bin's opening direction, wherever the object is; ``success``: in the designated bin with that
    angle within the limit; ``reason``: None on success, else why not (``"in bin B2, not A1"``, ``"brand name 120°
    from the opening (in)"``, ``"on the floor, not in A1"``)."""

    where: str
    in_designated: bool
    brand_angle_deg: float
    success: bool
    reason: str | None


def _inside_box(
    T_world_frame: NDArray[np.float64],
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    T_world_obj: NDArray[np.float64],
    product: ProductGeometry,
) -> tuple[bool, float]:
    """(the object's centre lies in the box [lo, hi] of the frame, how far its lowest point is above the frame's
    z = 0 floor (mm, negative: below))."""
    T_frame_obj = np.linalg.inv(T_world_frame) @ T_world_obj
    p = T_frame_obj[:3, 3]
    inside = bool(np.all(p >= lo) and np.all(p <= hi))
    # the object's reach straight down in the frame, in object coordinates
    down_obj = T_frame_obj[:3, :3].T @ np.array([0.0, 0.0, -1.0])
    return inside, float(p[2]) - product.support_mm(down_obj)


def _bin_box(b: BinSpec) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    depth, width, height = b.inner_mm
    return np.array([-depth / 2, -width / 2, 0.0]), np.array([depth / 2, width / 2, height])


def _tote_box(t: BoxSpec) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    length, width, _height = t.inner_mm
    # open at the top: in a heap, an object resting on others may stand with its centre above the rim, and it is
    # still in the tote; a released object is judged after it settled, so nothing above the tote is in the air
    return np.array([-length / 2, -width / 2, 0.0]), np.array([length / 2, width / 2, math.inf])


def _direction_word(n_bin: NDArray[np.float64]) -> str:
    """Which way a unit vector given in a bin's frame points, by its largest component: out of the opening, into the
    shelf, up, down or sideways."""
    k = int(np.argmax(np.abs(n_bin)))
    if k == 0:
        return "out" if n_bin[0] > 0 else "in"
    if k == 2:
        return "up" if n_bin[2] > 0 else "down"
    return "sideways"


def judge_place(
    T_world_obj: NDArray[np.float64],
    product: ProductGeometry,
    cell: CellDescription,
    designated_bin: str,
    max_angle_deg: float = MAX_BRAND_ANGLE_DEG,
) -> PlaceVerdict:
    """The place stage's outcome from the object's final pose (mm, world).

    The trials issue's rule: "place (final pose inside the designated bin with the brand-name face's normal
    pointing out of the bin within 45°)"; the paper's (Sec. VII-B): "The placement stage is success if the object
    is put in the designated bin with brandname facing outward".

    *Inside* a bin (or a tote): the object's centre lies in the bin's open-front inner box (the bin's frame: x in
    [-depth/2, depth/2], y in [-width/2, width/2], z in [0, height]; a tote's: its inner length × width, from its
    floor up without limit, as its top is open), **and** its lowest point is no more than
    :data:`FLOOR_TOLERANCE_MM` below that floor. The second test is required because the box is open at the front:
    an object tipping over the floor's front lip, or a pose sampled before it settled, can have its centre inside
    while it does not rest on the bin's floor (a settled object inside rests on the floor or on something on it,
    so its lowest point is at or above it). Shelf bins are tried in the shelf's order, then the totes; the first
    that holds the object names ``where``; none: ``"floor"``.

    The brand face's outward normal is ``(T_world_obj @ product.obj_to_brand())[:3, 2]``; its angle to the
    designated bin's :attr:`~robot.cell_spec.BinSpec.opening` must be at most ``max_angle_deg`` (degrees).

    Raises ValueError naming the field: ``T_world_obj`` not a finite 4×4 rigid transform, ``designated_bin`` not a
    shelf bin of ``cell`` (the message lists the bins), ``max_angle_deg`` not in (0, 180).
    """
    T = check_pose(np.asarray(T_world_obj, np.float64), "T_world_obj")
    bins = cell.shelf.bins
    names = [b.name for b in bins]
    if designated_bin not in names:
        raise ValueError(f"designated_bin: {designated_bin!r} is not a bin of the cell (bins: {', '.join(names)})")
    if not (math.isfinite(max_angle_deg) and 0.0 < max_angle_deg < 180.0):
        raise ValueError(f"max_angle_deg: an angle in (0, 180) degrees, got {max_angle_deg!r}")
    target = bins[names.index(designated_bin)]

    where, hanging = FLOOR, None
    places: list[tuple[str, NDArray[np.float64], tuple[NDArray[np.float64], NDArray[np.float64]]]] = [
        (b.name, b.pose.T, _bin_box(b)) for b in bins
    ]
    places += [(TOTE_PLACES.get(role, role), t.pose.T, _tote_box(t)) for role, t in cell.totes.items()]
    for name, T_world_place, (lo, hi) in places:
        inside, low_mm = _inside_box(T_world_place, lo, hi, T, product)
        if inside and low_mm >= -FLOOR_TOLERANCE_MM:
            where = name
            break
        if inside and hanging is None:
            hanging = (name, -low_mm)

    normal = (T @ product.obj_to_brand())[:3, 2]
    opening = target.opening
    cosine = float(np.clip(normal @ opening / (np.linalg.norm(normal) * np.linalg.norm(opening)), -1.0, 1.0))
    angle = math.degrees(math.acos(cosine))
    in_designated = where == designated_bin

    reason: str | None = None
    if where == FLOOR:
        reason = f"on the floor, not in {designated_bin}"
        if hanging is not None:
            reason += (
                f" (its centre is in {_place_words(hanging[0])} but it reaches {hanging[1]:.0f} mm below the floor:"
                " not resting in it)"
            )
    elif not in_designated:
        reason = f"in {_place_words(where)}, not {designated_bin}"
    elif angle > max_angle_deg:
        n_bin = target.pose.T[:3, :3].T @ normal
        reason = f"brand name {angle:.0f}° from the opening ({_direction_word(n_bin)}), over {max_angle_deg:g}°"
    return PlaceVerdict(where, in_designated, angle, reason is None, reason)


def _place_words(where: str) -> str:
    return _TOTE_WORDS.get(where, f"bin {where}")


@dataclass
class HoldMonitor:
    """Whether a tool held the object, sampled every control tick from lift (:meth:`start`) to release
    (:meth:`stop`): the runner passes ``instance in SimCell.held_by(tool)`` (or the real gripper's / vacuum
    sensor's reading) to :meth:`sample`.

    The trials issue's pick outcomes: "first pick (suction held the object from lift until release)" and "second
    pick / pick (the gripper held it without a drop until the place)"; the paper's "Pick Succ.: The picking stage is
    success if the robot can grasp the object without dropping it before placing it" and "“First Pick Succ.,” if
    the suction cup stably suck the item without dropping it".

    Samples before :meth:`start` and after :meth:`stop` are not recorded (the runner may sample every tick of the
    trial; only the span from lift to release counts). Times are seconds and must not go backwards.
    """

    samples: list[tuple[float, bool]] = field(default_factory=list)
    start_s: float | None = None
    stop_s: float | None = None

    def _time(self, t_s: float, what: str) -> float:
        if isinstance(t_s, bool) or not isinstance(t_s, int | float) or not math.isfinite(t_s):
            raise ValueError(f"{what}.t_s: a finite time (s), got {t_s!r}")
        last = self.samples[-1][0] if self.samples else self.start_s
        if last is not None and t_s < last:
            raise ValueError(f"{what}.t_s: time went backwards, {t_s} s after {last} s")
        return float(t_s)

    def start(self, t_s: float) -> None:
        """Begin watching (the lift), at ``t_s`` (s)."""
        if self.start_s is not None:
            raise RuntimeError(f"HoldMonitor.start: already started at {self.start_s} s")
        self.start_s = self._time(t_s, "start")

    def sample(self, t_s: float, held: bool | np.bool_) -> None:
        """Record whether the tool holds the object at ``t_s`` (s); ignored outside start … stop."""
        if not isinstance(held, bool | np.bool_):
            raise ValueError(f"sample.held: a bool, got {held!r}")
        if self.start_s is None or self.stop_s is not None:
            return
        self.samples.append((self._time(t_s, "sample"), bool(held)))

    def stop(self, t_s: float) -> None:
        """Stop watching (the release), at ``t_s`` (s)."""
        if self.start_s is None:
            raise RuntimeError("HoldMonitor.stop: not started")
        if self.stop_s is not None:
            raise RuntimeError(f"HoldMonitor.stop: already stopped at {self.stop_s} s")
        self.stop_s = self._time(t_s, "stop")

    @property
    def held_throughout(self) -> bool:
        """True only if there was at least one sample and the object was held at every one."""
        return bool(self.samples) and all(held for _, held in self.samples)

    @property
    def lost_at_s(self) -> float | None:
        """The time (s) of the first sample at which the object was not held; None if it never was lost."""
        return next((t for t, held in self.samples if not held), None)

    def trace(self) -> list[list[float]]:
        """The samples as rows ``[t_s, 1.0 held / 0.0 not]`` (for :attr:`robot.trial_record.TrialRecord.traces`)."""
        return [[t, 1.0 if held else 0.0] for t, held in self.samples]


class StageWatches:
    """The hold monitors of a trial's two pick stages (``first_pick``: the cup, ``pick``: the gripper) and the tools'
    traces: what both the simulated and the real evidence keep and report."""

    def __init__(self) -> None:
        self.monitors = {"first_pick": HoldMonitor(), "pick": HoldMonitor()}
        self.traces: dict[str, list[list[float]]] = {"gripper": [], "suction": []}

    def watching(self, stage: str) -> bool:
        monitor = self.monitors[stage]
        return monitor.start_s is not None and monitor.stop_s is None

    def stage_held(self, stage: str) -> bool:
        """Whether the tool of ``stage`` held the object from its lift until its release, sampled throughout."""
        return self.monitors[stage].held_throughout

    def lost_at_s(self, stage: str) -> float | None:
        """When (s of the cell's clock) the tool of ``stage`` lost the object, None where it did not."""
        return self.monitors[stage].lost_at_s

    def traces_json(self) -> dict[str, list[list[float]]]:
        out = dict(self.traces)
        out.update({f"held.{k}": m.trace() for k, m in self.monitors.items() if m.start_s is not None})
        return out
