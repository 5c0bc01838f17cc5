"""The placement trials' outcome judges on hand-placed final states in the paper's cell (no physics)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from robot.cell_spec import default_cell
from robot.grasps import ProductGeometry
from robot.place_check import FLOOR_TOLERANCE_MM, HoldMonitor, judge_place
from robot.shelf_bins import placed_brand_rotation
from synth.products import SPECS, demo_product

CELL = default_cell()
UP = np.array([0.0, 0.0, 1.0])


def _spec(brand: str) -> tuple[str, tuple[float, ...]]:
    shape, size = next((s, d) for b, s, d in SPECS if b == brand)
    return shape, size


# the demo catalog's real sizes: a box with its brand name on the front face, and a cylinder whose brand name is
# printed on the first 40 % of its wrap (so its normal is not the object's +x, as the default region's would be)
AURORA = ProductGeometry("demo-aurora", "box", dict(zip(("width", "depth", "height"), _spec("AURORA")[1], strict=True)))
_POLARIS = demo_product(next(i for i, s in enumerate(SPECS) if s[0] == "POLARIS"))
POLARIS = ProductGeometry(_POLARIS.slug, "cylinder", _POLARIS.size_mm, _POLARIS.brand_region.as_dict())
PRODUCTS = [AURORA, POLARIS]


def rot(axis: str, deg: float) -> NDArray[np.float64]:
    """A rotation about a world axis (degrees)."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis].astype(np.float64)


def brand_out_rotation(product: ProductGeometry, bin_name: str = "A1") -> NDArray[np.float64]:
    """``R_world_obj`` with the brand name facing straight out of the bin, text up."""
    opening = CELL.shelf.bin(bin_name).opening
    return placed_brand_rotation(opening) @ product.obj_to_brand()[:3, :3].T


def resting(
    product: ProductGeometry, R: NDArray[np.float64], floor_xyz: NDArray[np.float64], sink_mm: float = -1.0
) -> NDArray[np.float64]:
    """The object turned by ``R`` standing on the floor point ``floor_xyz`` (world, mm), ``sink_mm`` into it."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = floor_xyz + UP * (product.support_mm(R.T @ -UP) - sink_mm)
    return T


def in_bin(
    product: ProductGeometry, bin_name: str, turn: NDArray[np.float64] | None = None, sink_mm: float = -1.0
) -> NDArray[np.float64]:
    """In the middle of a bin's floor, brand out, then turned by ``turn`` (a world rotation) where given."""
    R = brand_out_rotation(product, bin_name)
    if turn is not None:
        R = turn @ R
    return resting(product, R, np.asarray(CELL.shelf.bin(bin_name).pose.xyz_mm), sink_mm)


def brand_normal(T: NDArray[np.float64], product: ProductGeometry) -> NDArray[np.float64]:
    return np.asarray((T @ product.obj_to_brand())[:3, 2])


@pytest.mark.parametrize("product", PRODUCTS, ids=lambda p: p.shape)
@pytest.mark.parametrize("bin_name", ["A1", "B3"])
def test_inside_the_designated_bin_brand_out_is_a_success(product: ProductGeometry, bin_name: str) -> None:
    T = in_bin(product, bin_name)
    v = judge_place(T, product, CELL, bin_name)
    assert (v.where, v.in_designated, v.success, v.reason) == (bin_name, True, True, None)
    assert v.brand_angle_deg == pytest.approx(0.0, abs=1e-6)


def test_the_cylinders_brand_name_is_on_its_wrap_not_along_the_object_x() -> None:
    # POLARIS's brand is centred about 72° round its wrap: brand out turns the object's +x away from the opening,
    # so a judge that took the object's axes for the brand's would fail this placement
    T = in_bin(POLARIS, "A1")
    assert math.degrees(math.acos(T[:3, 0] @ CELL.shelf.bin("A1").opening)) > 30.0
    assert judge_place(T, POLARIS, CELL, "A1").success


@pytest.mark.parametrize("product", PRODUCTS, ids=lambda p: p.shape)
def test_brand_in_fails_with_the_angle(product: ProductGeometry) -> None:
    T = in_bin(product, "A2", turn=rot("z", 180.0))
    assert brand_normal(T, product) @ CELL.shelf.bin("A2").opening == pytest.approx(-1.0)  # into the shelf
    v = judge_place(T, product, CELL, "A2")
    assert v.where == "A2" and v.in_designated and not v.success
    assert v.brand_angle_deg == pytest.approx(180.0, abs=1e-4)
    assert v.reason is not None and "180° from the opening (in)" in v.reason


@pytest.mark.parametrize("product", PRODUCTS, ids=lambda p: p.shape)
def test_brand_up_is_ninety_degrees_off_and_fails(product: ProductGeometry) -> None:
    # turned about the bin's lateral axis (world y here: the opening is +x) so the brand's normal points up
    T = in_bin(product, "B1", turn=rot("y", -90.0))
    assert brand_normal(T, product) @ UP == pytest.approx(1.0)
    v = judge_place(T, product, CELL, "B1")
    assert v.where == "B1" and not v.success
    assert v.brand_angle_deg == pytest.approx(90.0, abs=1e-4)
    assert v.reason is not None and "90° from the opening (up)" in v.reason


@pytest.mark.parametrize("product", PRODUCTS, ids=lambda p: p.shape)
@pytest.mark.parametrize("axis", ["z", "y"])  # yawed sideways, or tilted up
def test_around_the_45_degree_limit(product: ProductGeometry, axis: str) -> None:
    inside = judge_place(in_bin(product, "A1", turn=rot(axis, -44.0)), product, CELL, "A1")
    outside = judge_place(in_bin(product, "A1", turn=rot(axis, -46.0)), product, CELL, "A1")
    assert inside.success and inside.brand_angle_deg == pytest.approx(44.0, abs=1e-4)
    assert not outside.success and outside.brand_angle_deg == pytest.approx(46.0, abs=1e-4)
    assert outside.where == "A1" and outside.reason is not None and "46° from the opening" in outside.reason
    # the limit is the caller's to set
    assert judge_place(in_bin(product, "A1", turn=rot(axis, -46.0)), product, CELL, "A1", max_angle_deg=50.0).success


def test_a_lying_cylinder_with_its_brand_out_succeeds() -> None:
    # rolled 90° about the opening: the axis lies across the bin, the brand name still faces out
    T = in_bin(POLARIS, "A3", turn=rot("x", 90.0))
    assert abs(T[:3, 2] @ UP) < 1e-9
    assert judge_place(T, POLARIS, CELL, "A3").success


@pytest.mark.parametrize("product", PRODUCTS, ids=lambda p: p.shape)
def test_inside_another_bin_names_that_bin(product: ProductGeometry) -> None:
    v = judge_place(in_bin(product, "B2"), product, CELL, "A1")
    assert (v.where, v.in_designated, v.success) == ("B2", False, False)
    assert v.reason == "in bin B2, not A1"
    assert v.brand_angle_deg == pytest.approx(0.0, abs=1e-6)  # brand out, but in the wrong bin


def test_the_bin_box_ends_at_its_open_front() -> None:
    b = CELL.shelf.bin("A1")
    depth = b.inner_mm[0]
    T = in_bin(AURORA, "A1")
    for dx, where in ((depth / 2 - 1.0, "A1"), (depth / 2 + 1.0, "floor")):
        moved = T.copy()
        moved[:3, 3] += b.opening * dx
        assert judge_place(moved, AURORA, CELL, "A1").where == where


@pytest.mark.parametrize("product", PRODUCTS, ids=lambda p: p.shape)
def test_outside_the_shelf_is_the_floor(product: ProductGeometry) -> None:
    b = CELL.shelf.bin("A1")
    R = brand_out_rotation(product)
    # on the table in front of the shelf, brand out, and fallen under the table
    in_front = np.array(b.pose.xyz_mm) + b.opening * (b.inner_mm[0] / 2 + 150.0)
    in_front[2] = CELL.table_top_z_mm
    for T in (resting(product, R, in_front), resting(product, R, np.array([-490.0, 458.0, -700.0]))):
        v = judge_place(T, product, CELL, "A1")
        assert (v.where, v.in_designated, v.success) == ("floor", False, False)
        assert v.reason == "on the floor, not in A1"


def test_centre_inside_but_hanging_over_the_front_lip_is_not_in_the_bin() -> None:
    b = CELL.shelf.bin("A1")
    # pitched 60° forward over the floor's front edge, its centre just inside the opening and 10 mm up
    R = rot("y", 60.0) @ brand_out_rotation(AURORA)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.array(b.pose.xyz_mm) + b.opening * (b.inner_mm[0] / 2 - 10.0) + UP * 10.0
    v = judge_place(T, AURORA, CELL, "A1")
    assert v.where == "floor" and not v.success
    assert v.reason is not None and "centre is in bin A1" in v.reason and "below the floor" in v.reason


def test_an_object_sunk_into_the_floor_within_the_tolerance_still_rests_in_the_bin() -> None:
    ok = in_bin(AURORA, "A1", sink_mm=FLOOR_TOLERANCE_MM - 1.0)
    deep = in_bin(AURORA, "A1", sink_mm=FLOOR_TOLERANCE_MM + 1.0)
    assert judge_place(ok, AURORA, CELL, "A1").success
    assert judge_place(deep, AURORA, CELL, "A1").where == "floor"


@pytest.mark.parametrize("product", PRODUCTS, ids=lambda p: p.shape)
def test_inside_the_totes(product: ProductGeometry) -> None:
    brand_up = product.obj_to_brand()[:3, :3].T  # the brand's normal along world z, as in a BN-UP scene
    tote = resting(product, brand_up, np.array([50.0, -20.0, 0.0]))
    v = judge_place(tote, product, CELL, "A1")
    assert (v.where, v.success, v.reason) == ("tote", False, "in the cluttered tote, not A1")
    assert v.brand_angle_deg == pytest.approx(90.0, abs=1e-4)
    # on top of a heap, its centre above the rim: still in the (open-topped) tote
    heaped = tote.copy()
    heaped[2, 3] += CELL.totes["cluttered"].inner_mm[2]
    assert judge_place(heaped, product, CELL, "A1").where == "tote"
    put_down = resting(product, brand_up, np.array(CELL.totes["uncluttered"].pose.xyz_mm))
    v = judge_place(put_down, product, CELL, "B2")
    assert (v.where, v.reason) == ("uncluttered", "in the uncluttered tote, not B2")


def test_bad_inputs_name_the_field() -> None:
    T = in_bin(AURORA, "A1")
    with pytest.raises(ValueError, match=r"designated_bin: 'C9' is not a bin of the cell \(bins: A1, A2, A3, B1"):
        judge_place(T, AURORA, CELL, "C9")
    with pytest.raises(ValueError, match="designated_bin: 'tote'"):
        judge_place(T, AURORA, CELL, "tote")
    for bad in (np.eye(3), np.full((4, 4), np.nan), np.diag([2.0, 1.0, 1.0, 1.0]), np.diag([-1.0, 1.0, 1.0, 1.0])):
        with pytest.raises(ValueError, match="T_world_obj"):
            judge_place(bad, AURORA, CELL, "A1")
    for angle in (0.0, 180.0, math.nan):
        with pytest.raises(ValueError, match="max_angle_deg"):
            judge_place(T, AURORA, CELL, "A1", max_angle_deg=angle)


# --- HoldMonitor -------------------------------------------------------------------------------------------------


def test_held_from_lift_to_release() -> None:
    m = HoldMonitor()
    m.sample(0.0, False)  # before the lift (the tool still closing): not counted
    m.start(0.1)
    for k in range(1, 6):
        m.sample(0.1 + 0.002 * k, True)
    m.stop(0.2)
    m.sample(0.21, False)  # after the release: not counted
    assert m.held_throughout and m.lost_at_s is None
    assert m.trace() == [[pytest.approx(0.1 + 0.002 * k), 1.0] for k in range(1, 6)]


def test_lost_mid_lift() -> None:
    m = HoldMonitor()
    m.start(1.0)
    for t, held in ((1.01, True), (1.02, True), (1.03, False), (1.04, True), (1.05, False)):
        m.sample(t, held)
    m.stop(1.06)
    assert not m.held_throughout
    assert m.lost_at_s == pytest.approx(1.03)
    assert [row[1] for row in m.trace()] == [1.0, 1.0, 0.0, 1.0, 0.0]


def test_no_samples_is_not_held() -> None:
    m = HoldMonitor()
    assert not m.held_throughout and m.lost_at_s is None and m.trace() == []
    m.start(0.0)
    m.stop(0.5)
    assert not m.held_throughout


def test_hold_monitor_refuses_bad_use() -> None:
    m = HoldMonitor()
    with pytest.raises(RuntimeError, match="not started"):
        m.stop(1.0)
    m.start(1.0)
    with pytest.raises(RuntimeError, match="already started"):
        m.start(1.0)
    with pytest.raises(ValueError, match="backwards"):
        m.sample(0.5, True)
    with pytest.raises(ValueError, match=r"sample\.t_s"):
        m.sample(math.inf, True)
    with pytest.raises(ValueError, match=r"sample\.held"):
        m.sample(1.1, 1)  # type: ignore[arg-type]
    m.sample(1.1, np.bool_(True))  # what `instance in frozenset` or a numpy comparison gives
    m.stop(1.2)
    with pytest.raises(RuntimeError, match="already stopped"):
        m.stop(1.3)
    assert m.held_throughout
