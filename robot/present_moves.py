"""The UR3's motions that present an object free of the clutter (the active method's Fig. 3b and 3c), each chosen
among candidates by trying it whole on a twin of the arm before the real one moves.

A fixed sequence of straight lines and joint moves fails for some of the places a suction pick leaves the arm in:
turned cup-up right above the cluttered tote's near wall the wrist dips into the wall, and a half turn about one
axis can pass the wrist through a singularity (joint 5 flips by 180°). So every presentation has candidates — where
the cup turns, about which horizontal axis, how high the object is carried to the uncluttered tote — and the first
whose every waypoint a twin of the arm can solve and clear (:class:`robot.arms.SimPathArm`'s checks: reach, joint
limits, jumps, the links against the totes, the shelf and the table) is the one the arm makes. Both halves of a
presentation — to the object's release and back home after it — are tried before the first half moves.

Units: millimetres, radians; ``T_world_*`` TCP poses of the cup in the cell's world frame (the cluttered tote's
floor centre, z up).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from capture.hardware import ArmError
from robot.arms import SimPathArm
from robot.grasps import translation
from robot.place_route import RouteArm

# where the cup turns (world, mm): high, the object swinging round the lip clear of the tote; the paper's layout
# has the UR3 behind the tote's -y wall, so the first candidates lean toward the tote's centre
TURN_AT_MM: tuple[tuple[float, float, float], ...] = (
    (0.0, -150.0, 350.0),
    (0.0, -90.0, 380.0),
    (0.0, -60.0, 420.0),
    (60.0, -100.0, 400.0),
    (-60.0, -100.0, 400.0),
)
# the cup's turn from pointing down to pointing up: about world x one way or the other, or about world y
TURN_AXES: tuple[tuple[str, float], ...] = (("x", 1.0), ("x", -1.0), ("y", 1.0), ("y", -1.0))
PRESENT_AT_MM = (0.0, -30.0, 280.0)  # where the UR3 holds a turned object for the fixed camera and the UR5
HAND_OVER_DROP_MM = 40.0  # how far the cup backs off (along its axis) once the UR5 holds the object
CARRY_Z_MM = (300.0, 360.0, 250.0)  # how high the object is lifted before the move to the uncluttered tote
SET_DOWN_SPEED_MM_S = 100.0  # a set-down's descent until contact: the object meets the floor at this speed
LOWEST_CUP_MM = 40.0  # and goes on down at most until the cup is this high above the floor (every product is thicker)

Moves = Callable[[RouteArm], None]


class NoPresentation(ArmError):
    """No candidate of a presentation could be made whole; the message says why the first ones failed."""


@dataclass(frozen=True, eq=False)
class Presentation:
    """A presentation's two halves: ``approach`` (from where the arm stands to the object's release or hand-over)
    and ``leave`` (from there home), and what the candidate was (``what``: for the state log)."""

    approach: Moves
    leave: Moves
    what: str


def first_clear(arm: SimPathArm, T_flange_tcp: NDArray[np.float64], candidates: Iterator[Presentation]) -> Presentation:
    """The first of ``candidates`` a twin of ``arm`` makes whole (both halves), or :class:`NoPresentation` naming
    the first distinct reasons the others failed."""
    reasons: list[str] = []
    tried = 0
    for candidate in candidates:
        tried += 1
        twin = RouteArm(arm.twin(), T_flange_tcp)
        try:
            candidate.approach(twin)
            candidate.leave(twin)
        except ArmError as e:
            reasons.append(str(e))
            continue
        return candidate
    shown = "; ".join(list(dict.fromkeys(reasons))[:2]) or "no candidate"
    raise NoPresentation(f"no clear path among {tried} candidates: {shown}")


def cup_down(xyz: Sequence[float]) -> NDArray[np.float64]:
    """A cup TCP pose at ``xyz`` (world, mm) pointing straight down (tool z along world −z, tool x along world x)."""
    T = np.diag([1.0, -1.0, -1.0, 1.0])
    T[:3, 3] = xyz
    return T


def cup_down_like(T_world_tcp: NDArray[np.float64], xyz: Sequence[float]) -> NDArray[np.float64]:
    """A cup TCP pose at ``xyz`` (world, mm) pointing straight down, turned about the vertical as ``T_world_tcp``
    is (its x axis projected on the horizontal): a straight line from there turns the wrist as little as it can."""
    T = cup_down(xyz)
    x = np.array([T_world_tcp[0, 0], T_world_tcp[1, 0], 0.0])
    if float(np.linalg.norm(x)) < 1e-6:  # pointing along x: its y axis says the heading
        x = np.array([T_world_tcp[1, 1], -T_world_tcp[0, 1], 0.0])
    x /= np.linalg.norm(x)
    z = np.array([0.0, 0.0, -1.0])
    T[:3, 0], T[:3, 1], T[:3, 2] = x, np.cross(z, x), z
    return T


def _turned(T: NDArray[np.float64], axis: str, sign: float, degrees: float) -> NDArray[np.float64]:
    """``T`` rotated by ``sign · degrees`` about the world axis ``axis`` ("x", "y" or "z") through its own origin."""
    a = math.radians(sign * degrees)
    c, s = math.cos(a), math.sin(a)
    R = {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]
    out = T.copy()
    out[:3, :3] = R @ T[:3, :3]
    return out


def _back_off_home(up: NDArray[np.float64], home_joints: NDArray[np.float64]) -> Moves:
    """From the hand-over pose ``up``: straight down along the cup's axis off the object first (a cup swinging home
    from under it would drag it out of the fingers), then home."""
    away = up @ translation((0.0, 0.0, -HAND_OVER_DROP_MM))

    def leave(arm: RouteArm) -> None:
        arm.line(away)
        arm.joints(home_joints)

    return leave


def fold_home(arm: RouteArm, home_joints: NDArray[np.float64]) -> None:
    """Home (``home_joints``, rad) in two joint moves: the arm folded where it points first (shoulder lift, elbow
    and wrist 1 as at home; the base and the last two wrist joints as they are), which lifts the upper arm clear
    of whatever lies in front of the base, then turned home."""
    q = np.asarray(arm.arm.actual_joints(), np.float64).copy()
    q[1:4] = np.asarray(home_joints, np.float64)[1:4]
    arm.joints(q)
    arm.joints(home_joints)


def _turn(high: NDArray[np.float64], turned: Sequence[NDArray[np.float64]], up: NDArray[np.float64]) -> Moves:
    """Straight to ``high``, through the ``turned`` poses (straight lines; a single pose: a joint move), straight
    to ``up``."""

    def approach(arm: RouteArm) -> None:
        arm.line(high)
        if len(turned) == 1:
            arm.pose(turned[0])
        else:
            arm.path(turned)
        arm.line(up)

    return approach


def yaw_onto_deg(T_world_tcp: NDArray[np.float64], axis_tcp: NDArray[np.float64], target_xy: Sequence[float]) -> float:
    """The turn about the vertical (degrees, in [−90, 90)) that brings ``axis_tcp`` (a direction in the cup's frame)
    of the cup at ``T_world_tcp`` onto the world horizontal direction ``target_xy``, as a line (either way along
    it), in the horizontal plane."""
    a = T_world_tcp[:3, :3] @ np.asarray(axis_tcp, np.float64)
    tx, ty = (float(v) for v in target_xy)
    yaw = math.degrees(math.atan2(a[0] * ty - a[1] * tx, a[0] * tx + a[1] * ty))
    return (yaw + 90.0) % 180.0 - 90.0  # a line: half a turn brings it back


def across_turn_yaw_deg(T_world_tcp: NDArray[np.float64], axis_tcp: NDArray[np.float64], turn_axis: str) -> float:
    """The turn about the vertical (degrees, in [−90, 90)) that brings ``axis_tcp`` (a direction in the cup's
    frame: a held cylinder's axis) of the cup at ``T_world_tcp`` square across the world ``turn_axis`` ("x" or
    "y"), in the horizontal plane."""
    return yaw_onto_deg(T_world_tcp, axis_tcp, (1.0, 0.0) if turn_axis == "y" else (0.0, 1.0))


def turn_up_candidates(
    T_world_tcp: NDArray[np.float64],
    home_joints: NDArray[np.float64],
    turn_at_mm: Sequence[Sequence[float]] = TURN_AT_MM,
    axes: Sequence[tuple[str, float]] = TURN_AXES,
    present_at_mm: Sequence[float] = PRESENT_AT_MM,
    hold_axis_tcp: NDArray[np.float64] | None = None,
) -> Iterator[Presentation]:
    """Fig. 3c: straight from the lift (the cup at ``T_world_tcp``) to a turn point, the cup turned up in two quarter
    turns (a half turn has no unique axis), carried to ``present_at_mm`` where the fixed camera sees the object's
    underside and the UR5 takes it; then the cup backs off along its axis and the arm goes home (``home_joints``,
    rad). Where every straight turn passes the wrist through a singularity (joint 5 flips), a joint move turns it,
    last.

    ``hold_axis_tcp`` (the cup's frame; None for a flat face): the line along which the cup holds a curved surface
    (a lying cylinder's axis, :func:`robot.suction_points.surface_axis`). A held cylinder turned about an axis
    parallel to that line hangs on the lip's two sides only and rolls off as it passes sideways; turned about an
    axis across it, the whole contact bears the load. So those candidates first turn the cup about the vertical at
    the turn point until the line lies across their turn axis, and the unturned ones follow."""

    def at_present(T: NDArray[np.float64]) -> NDArray[np.float64]:
        up = T.copy()
        up[:3, 3] = present_at_mm
        return up

    for line in ([hold_axis_tcp] if hold_axis_tcp is not None else []) + [None]:
        for xyz in turn_at_mm:
            level = cup_down_like(T_world_tcp, xyz)
            where = ", ".join(f"{v:.0f}" for v in xyz)
            for axis, sign in axes:
                high, turn = level, ""
                if line is not None:
                    deg = across_turn_yaw_deg(level, line, axis)
                    high, turn = _turned(level, "z", 1.0, deg), f", the held line turned {deg:+.0f}° across"
                half = _turned(high, axis, sign, 180.0)
                approach = _turn(high, [_turned(high, axis, sign, 90.0), half], at_present(half))
                what = f"turned about {'+' if sign > 0 else '-'}{axis} at ({where}) mm{turn}"
                yield Presentation(approach, _back_off_home(at_present(half), home_joints), what)
    for xyz in turn_at_mm:
        high = cup_down_like(T_world_tcp, xyz)
        half = _turned(high, "x", 1.0, 180.0)
        where = ", ".join(f"{v:.0f}" for v in xyz)
        approach, leave = _turn(high, [half], at_present(half)), _back_off_home(at_present(half), home_joints)
        yield Presentation(approach, leave, f"turned by a joint move at ({where}) mm")


def set_down_tcp(T_world_lift_tcp: NDArray[np.float64], xyz: Sequence[float], turn_deg: float) -> NDArray[np.float64]:
    """The cup at ``xyz`` (world, mm) pointing straight down, turned about the vertical by ``turn_deg`` from the
    heading it had at the suction's lift (``T_world_lift_tcp``): how a set-down holds the object."""
    return _turned(cup_down_like(T_world_lift_tcp, xyz), "z", 1.0, turn_deg)


def put_down_candidates(
    T_world_lift_tcp: NDArray[np.float64],
    spots_mm: Sequence[Sequence[float]],
    touch_above_floor_mm: float,
    home_joints: NDArray[np.float64],
    carry_z_mm: Sequence[float] = CARRY_Z_MM,
    turns_deg: Sequence[float] = (0.0,),
    before_descent: Callable[[], None] | None = None,
) -> Iterator[Presentation]:
    """Fig. 3b: from the suction's lift (``T_world_lift_tcp``) straight up to a carry height, over a spot on the
    uncluttered tote's floor (``spots_mm``: world x, y, floor z, best first), at least 100 mm above where the
    object should touch that floor (the cup ``touch_above_floor_mm`` above it: as high as it was above what the
    object stood on when it was taken), then down at ``SET_DOWN_SPEED_MM_S`` until the arm feels the object meet
    the floor (a descent until contact, on down to the cup ``LOWEST_CUP_MM`` above the floor at most: an object
    taken from on top of another, or one that turned on the cup during the carry, hangs lower or higher than
    expected, and one let go above the floor lands on a corner and may fall brand-away); the vacuum then goes off,
    the arm back up and home.

    ``turns_deg``: the headings to set the object down at, best first, each a turn about the vertical (degrees)
    from the one it was held at (:func:`set_down_tcp`): an object as long as the tote is wide meets its rim unless
    turned along the tote, and the UR5's fingers need room beside it (see
    :meth:`robot.sim_suction_chain.SuctionChain.set_down_turns`). ``before_descent`` (None: nothing) is called
    over the spot, before the descent: where a cell asks its sensors how the carry went.

    Each candidate's joint move takes the arm over the spot in the configuration nearest where it stands, and home
    from there; after them all, the same candidates again reaching it elbow up (the configuration nearest home's)
    and going home folded first (:func:`fold_home`): from a turned presentation the nearest configuration may be
    elbow down, and the joint move over dips the upper arm into the cluttered tote's near wall (in a full FCN run,
    43 objects held up for the UR5 whose brand name no view showed could not be set down for another look)."""
    for elbow_up in (False, True):
        yield from _put_downs(
            T_world_lift_tcp,
            spots_mm,
            touch_above_floor_mm,
            home_joints,
            carry_z_mm,
            turns_deg,
            before_descent,
            elbow_up,
        )


def _put_downs(
    T_world_lift_tcp: NDArray[np.float64],
    spots_mm: Sequence[Sequence[float]],
    touch_above_floor_mm: float,
    home_joints: NDArray[np.float64],
    carry_z_mm: Sequence[float],
    turns_deg: Sequence[float],
    before_descent: Callable[[], None] | None,
    elbow_up: bool,
) -> Iterator[Presentation]:
    """:func:`put_down_candidates`' candidates: over the spot in the configuration nearest where the arm stands and
    straight home, or (``elbow_up``) in the one nearest home's and home folded first."""
    for turn_deg in turns_deg:
        turn = f", turned {turn_deg:+.0f}°" if turn_deg else ""
        for spot in spots_mm:
            x, y, floor = (float(v) for v in spot)
            deepest = set_down_tcp(T_world_lift_tcp, (x, y, floor + LOWEST_CUP_MM), turn_deg)
            for z in carry_z_mm:
                lifted = T_world_lift_tcp.copy()
                lifted[2, 3] = max(float(lifted[2, 3]), z)
                above = deepest.copy()
                above[2, 3] = max(z, floor + touch_above_floor_mm + 100.0)

                def approach(arm: RouteArm, lifted: NDArray[np.float64] = lifted, above: NDArray[np.float64] = above,
                             deepest: NDArray[np.float64] = deepest) -> None:  # fmt: skip
                    arm.line(lifted)
                    if elbow_up:
                        arm.pose_like(above, home_joints)
                    else:
                        arm.pose(above)
                    if before_descent is not None:
                        before_descent()
                    arm.until_contact(deepest, SET_DOWN_SPEED_MM_S)

                def leave(arm: RouteArm, above: NDArray[np.float64] = above) -> None:
                    arm.line(above)
                    if elbow_up:
                        fold_home(arm, home_joints)
                    else:
                        arm.joints(home_joints)

                how = ", elbow up" if elbow_up else ""
                what = f"set down at ({x:.0f}, {y:.0f}) mm{turn}, carried at z = {z:.0f} mm{how}"
                yield Presentation(approach, leave, what)


def set_down_after_turn_candidates(
    T_world_down: NDArray[np.float64],
    spots_mm: Sequence[Sequence[float]],
    touch_above_floor_mm: float,
    home_joints: NDArray[np.float64],
    turn_at_mm: Sequence[Sequence[float]] = TURN_AT_MM,
    turns_deg: Sequence[float] = (0.0,),
    before_descent: Callable[[], None] | None = None,
) -> Iterator[Presentation]:
    """Fig. 3b after a turned presentation showed nothing: a joint move back to the cup pointing down as at the lift
    (``T_world_down``, so the object hangs as it lay) at a turn point, then the put-down of
    :func:`put_down_candidates` from there (``turns_deg``, ``before_descent``: as there; its elbow-up candidates
    after its others, turn point by turn point). The cup covered part of the face it holds: set down and let go,
    that face is seen again."""
    for xyz in turn_at_mm:
        back = cup_down_like(T_world_down, xyz)
        where = ", ".join(f"{v:.0f}" for v in xyz)
        puts = put_down_candidates(
            back, spots_mm, touch_above_floor_mm, home_joints, turns_deg=turns_deg, before_descent=before_descent
        )
        for put in puts:

            def approach(arm: RouteArm, back: NDArray[np.float64] = back, put: Presentation = put) -> None:
                arm.pose(back)
                put.approach(arm)

            yield Presentation(approach, put.leave, f"turned back cup-down at ({where}) mm, {put.what}")


# the sides shown in turn: the cup (pointing down as at the lift) first turned about the vertical by ``yaw``, then a
# quarter turn about world y; the UR3 stands behind the tote's -y wall and cannot point its cup along ±y, so the
# faces along ±y are brought round by the yaw first
SIDE_VIEWS: tuple[tuple[float, float], ...] = ((0.0, 1.0), (0.0, -1.0), (90.0, 1.0), (90.0, -1.0))


def side_view_candidates(
    T_world_tcp: NDArray[np.float64],
    T_world_down: NDArray[np.float64],
    home_joints: NDArray[np.float64],
    views: Sequence[tuple[float, float]] = SIDE_VIEWS,
    present_at_mm: Sequence[float] = PRESENT_AT_MM,
) -> Iterator[tuple[str, Iterator[Presentation]]]:
    """The object's four sides shown to the fixed camera in turn (a brand name on a side is seen neither from above
    nor from below): for each of ``views`` (:data:`SIDE_VIEWS`) of ``T_world_down`` (the cup pointing down as at
    the lift), the candidates from where the cup is now (``T_world_tcp``): straight up to the turn height, a joint
    move to the turned cup there, straight to ``present_at_mm``."""
    height = max(float(T_world_tcp[2, 3]), TURN_AT_MM[0][2])
    for yaw, sign in views:
        name = f"turned {yaw:.0f}° about the vertical and a quarter turn about {'+' if sign > 0 else '-'}y"

        def candidates(yaw: float = yaw, sign: float = sign, name: str = name) -> Iterator[Presentation]:
            for xyz in TURN_AT_MM:
                high = _turned(_turned(cup_down_like(T_world_down, xyz), "z", 1.0, yaw), "y", sign, 90.0)
                up = high.copy()
                up[:3, 3] = present_at_mm
                lifted = T_world_tcp.copy()
                lifted[2, 3] = max(height, float(xyz[2]))

                def approach(arm: RouteArm, lifted: NDArray[np.float64] = lifted, high: NDArray[np.float64] = high,
                             up: NDArray[np.float64] = up) -> None:  # fmt: skip
                    arm.line(lifted)
                    arm.pose(high)
                    arm.line(up)

                where = ", ".join(f"{v:.0f}" for v in xyz)
                yield Presentation(approach, _back_off_home(up, home_joints), f"{name} at ({where}) mm")

        yield name, candidates()
