"""The place in a shelf bin: the brand name facing out, and the spot clear of what the run put there before."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from robot.grasps import PRE_GRASP_MM, GraspPlan, TwoFingerTool
from robot.shelf_bins import BinContents, Footprint, PlacePlan, ShelfBin, plan_grasp_into_bin
from tests.robot.test_grasps import JUNO, _measured, _product
from tests.robot.test_perception import Thing, brand_up_box, brand_up_cylinder

TOOL = TwoFingerTool()
BIN = ShelfBin(floor_centre_world=(800.0, 0.0, 300.0), opening_world=(-1.0, 0.0, 0.0), inner_size_mm=(300, 250, 200))
# the simulated cell's bins: 200 mm wide, 220 deep, the product pushed back to 8 mm from the back wall
CELL_BIN = ShelfBin((800.0, 0.0, 300.0), (-1.0, 0.0, 0.0), (200.0, 220.0, 230.0), 15.0, 25.0, back_gap_mm=8.0)


def _into(thing: Thing, slug: str, shelf_bin: ShelfBin) -> GraspPlan:
    return plan_grasp_into_bin(_measured(thing, slug), _product(thing, slug), TOOL, shelf_bin)


def _placed(thing: Thing, slug: str, shelf_bin: ShelfBin) -> PlacePlan:
    plan = _into(thing, slug, shelf_bin)
    assert plan.grasp is not None and plan.grasp.place is not None, plan.reason
    return plan.grasp.place


def _fill(thing: Thing, slug: str, shelf_bin: ShelfBin, n: int) -> tuple[list[PlacePlan], str | None]:
    """Place ``n`` copies one after another, each clear of those before: their plans, and why the next found none."""
    contents, plans = BinContents(), list[PlacePlan]()
    for _ in range(n):
        plan = _into(thing, slug, replace(shelf_bin, taken=contents.taken("A1")))
        if plan.grasp is None:
            return plans, plan.reason
        assert plan.grasp.place is not None
        plans.append(plan.grasp.place)
        contents.add("A1", plan.grasp.place.footprint)
    return plans, None


def test_after_the_place_the_brand_name_faces_out_of_the_bin_reading_horizontally() -> None:
    thing = brand_up_box(JUNO, yaw_deg=30.0, x_mm=20.0, y_mm=10.0)
    g = _into(thing, "demo-juno", BIN).grasp
    assert g is not None and g.place is not None
    place = g.place
    opening = np.array(BIN.opening_world)
    np.testing.assert_allclose(place.T_world_brand[:3, 2], opening, atol=1e-9)  # the normal out of the bin
    assert abs(place.T_world_brand[2, 0]) < 1e-9  # reading horizontal ...
    np.testing.assert_allclose(place.T_world_brand[:3, 1], [0.0, 0.0, 1.0], atol=1e-9)  # ... and the text upright
    # left to right for someone looking into the bin (standing on the opening's side, facing -opening)
    viewer_right = np.cross(-opening, [0.0, 0.0, 1.0])
    assert place.T_world_brand[:3, 0] @ viewer_right > 0.999
    # the object stays rigid in the gripper: pick and place poses relate object and TCP the same way
    np.testing.assert_allclose(
        np.linalg.inv(place.T_world_obj) @ place.T_world_tcp, np.linalg.inv(g.T_world_obj) @ g.T_world_tcp, atol=1e-9
    )
    # the brand face 15 mm inside the opening, the box standing on its 125 × 85 base above the floor
    front = BIN.floor_centre_world[0] - BIN.inner_size_mm[1] / 2
    assert place.T_world_brand[0, 3] == pytest.approx(front + BIN.front_inset_mm)
    bottom = place.T_world_obj[2, 3] - 65.0 / 2
    assert BIN.floor_centre_world[2] + BIN.release_mm <= bottom <= BIN.floor_centre_world[2] + 20.0
    # the gripper enters through the opening, horizontally
    np.testing.assert_allclose(place.T_world_tcp[:3, 2], -opening, atol=1e-9)
    np.testing.assert_allclose(
        place.T_world_pre_tcp[:3, 3], place.T_world_tcp[:3, 3] + PRE_GRASP_MM * opening, atol=1e-9
    )


def test_a_placed_cylinder_stands_on_its_cap_with_the_label_facing_out() -> None:
    thing = brand_up_cylinder(radius=36.0, height=120.0, yaw_deg=70.0)
    bin_y = ShelfBin((0.0, 900.0, 400.0), (0.0, -1.0, 0.0), (300.0, 250.0, 200.0))
    g = _into(thing, "demo-orbit", bin_y).grasp
    assert g is not None and g.place is not None
    axis = g.place.T_world_obj[:3, 2]
    assert abs(axis[2]) > 0.999  # upright
    np.testing.assert_allclose(g.place.T_world_brand[:3, 2], [0.0, -1.0, 0.0], atol=1e-9)


def test_a_bin_too_small_for_the_placed_product_refuses_the_grasp() -> None:
    thing = brand_up_box(JUNO)
    low = ShelfBin((800.0, 0.0, 300.0), (-1.0, 0.0, 0.0), (300.0, 250.0, 60.0))
    plan = _into(thing, "demo-juno", low)
    assert not plan.ok and plan.reason is not None and "does not fit the bin" in plan.reason


def test_the_flipped_twin_turns_the_gripper_but_places_the_object_alike() -> None:
    thing = brand_up_box(JUNO, yaw_deg=10.0)
    g = _into(thing, "demo-juno", BIN).grasp
    assert g is not None and g.place is not None
    twin = g.flipped()
    assert twin.place is not None
    np.testing.assert_allclose(twin.T_world_tcp[:3, 3], g.T_world_tcp[:3, 3])
    np.testing.assert_allclose(twin.T_world_tcp[:3, 2], g.T_world_tcp[:3, 2])
    np.testing.assert_allclose(twin.T_world_tcp[:3, 1], -g.T_world_tcp[:3, 1])
    np.testing.assert_allclose(
        np.linalg.inv(twin.T_world_obj) @ twin.T_world_tcp @ np.linalg.inv(twin.place.T_world_tcp),
        np.linalg.inv(g.place.T_world_obj),
        atol=1e-9,
    )


def test_an_empty_bin_takes_the_product_against_its_back_wall_centred() -> None:
    place = _placed(brand_up_box(JUNO, yaw_deg=30.0), "demo-juno", CELL_BIN)
    fp = place.footprint
    # 220 mm deep, 8 mm left to the back wall: the box (85 mm deep, brand out) from 127 to 212 mm in
    assert fp.back_mm == pytest.approx(220.0 - 8.0) and fp.back_mm - fp.front_mm == pytest.approx(85.0)
    assert fp.left_mm == pytest.approx(-62.5) and fp.right_mm == pytest.approx(62.5)
    # the footprint is where the plan puts the object: its centre 169.5 mm in from the opening at x = 690
    assert place.T_world_obj[0, 3] == pytest.approx(690.0 + (fp.front_mm + fp.back_mm) / 2)
    assert place.T_world_obj[1, 3] == pytest.approx(0.0, abs=1e-9)


def test_a_second_copy_goes_in_front_of_the_first_clear_of_it_all_the_way_in() -> None:
    thing = brand_up_box(JUNO, yaw_deg=30.0)
    (first, second), _ = _fill(thing, "demo-juno", CELL_BIN, 2)
    # 125 mm wide with the fingers round it: no room beside it in a 200 mm bin, so in front, 10 mm apart
    assert second.footprint.back_mm == pytest.approx(first.footprint.front_mm - 10.0)
    assert second.footprint.front_mm >= 15.0 - 1e-9  # its brand face still inside the opening
    assert second.T_world_obj[0, 3] < first.T_world_obj[0, 3] - 85.0  # nearer the opening (at x = 690)
    np.testing.assert_allclose(second.T_world_brand[:3, 2], first.T_world_brand[:3, 2])  # both brand out


def test_narrow_products_stand_side_by_side_before_one_goes_in_front() -> None:
    thin = {"width": 40.0, "depth": 60.0, "height": 50.0}  # 40 mm across the bin
    thing = Thing("box", thin, brand_up_box(JUNO).T_world_obj, brand_up_box(JUNO).region)
    plans, _ = _fill(thing, "demo-thin", replace(CELL_BIN, inner_size_mm=(300.0, 220.0, 230.0)), 3)
    first, second, third = (p.footprint for p in plans)
    assert first.back_mm == second.back_mm == third.back_mm == pytest.approx(212.0)  # all against the back wall
    assert first.left_mm == pytest.approx(-20.0)  # the first centred, the others beside it, clear of each other
    for a, b in ((first, second), (first, third), (second, third)):
        assert not a.meets(b, 20.0, 0.0)


def test_a_full_bin_refuses_the_grasp_and_says_why() -> None:
    plans, reason = _fill(brand_up_box(JUNO, yaw_deg=30.0), "demo-juno", CELL_BIN, 4)
    assert len(plans) == 2  # 85 + 10 + 85 mm of the 197 between the back gap and the front inset
    assert reason is not None and reason.startswith("no room in the bin: demo-juno placed brand out takes")
    assert "the 2 object(s) in the 200 mm wide bin" in reason


def test_a_footprint_meets_another_only_within_both_gaps() -> None:
    a = Footprint(-50.0, 50.0, 100.0, 200.0)
    assert a.meets(Footprint(60.0, 120.0, 100.0, 200.0), 25.0, 10.0)  # 10 mm apart across: within 25
    assert not a.meets(Footprint(80.0, 120.0, 100.0, 200.0), 25.0, 10.0)  # 30 mm apart across
    assert a.meets(Footprint(-50.0, 50.0, 20.0, 95.0), 25.0, 10.0)  # 5 mm in front: within 10
    assert not a.meets(Footprint(-50.0, 50.0, 20.0, 85.0), 25.0, 10.0)  # 15 mm in front
    with pytest.raises(ValueError, match="back_gap_mm"):
        ShelfBin((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (300.0, 250.0, 200.0), back_gap_mm=-1.0)
    with pytest.raises(ValueError, match="opening_world"):
        ShelfBin((0.0, 0.0, 0.0), (1.0, 0.0, 0.5), (300.0, 250.0, 200.0))
