"""The view plan: the 31-view cap, aim, reachability, clearance and the joint-space tour."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from capture.cell import Cell
from capture.kinematics import forward_kinematics, pose_error, within_limits
from capture.plan import VIEWS, cap_directions, clearance_problem, icosphere, plan_views


def test_twice_subdivided_icosphere_keeps_31_vertices_at_40_degrees_and_above() -> None:
    P = icosphere(2)
    assert P.shape == (162, 3)
    np.testing.assert_allclose(np.linalg.norm(P, axis=1), 1.0, atol=1e-12)
    assert np.isclose(P[:, 2].max(), 1.0)  # a vertex at the zenith
    for azimuth in (0.0, 17.0, 36.0, 90.0):  # a turn about the vertical changes no elevation
        d = cap_directions(40.0, azimuth)
        assert len(d) == VIEWS
        elevations = np.degrees(np.arcsin(d[:, 2]))
        assert elevations.min() >= 40.0
        assert np.allclose(np.sort(np.unique(np.round(elevations, 1))), [42.4, 46.4, 58.3, 63.4, 74.1, 90.0])
    assert len(cap_directions(30.0)) > VIEWS  # the next ring (31.7°) is what 40° leaves out


def test_default_plan_has_31_reachable_views_aimed_at_the_tote() -> None:
    cell = Cell()
    plan = plan_views(cell)
    assert len(plan.views) == VIEWS and len(plan.reachable) == VIEWS
    assert sorted(v.sphere_index for v in plan.views) == list(range(VIEWS))
    assert [v.index for v in plan.views] == list(range(VIEWS))
    for v in plan.views:
        assert v.elevation_deg >= 40.0 and v.reason is None and v.joints is not None
        assert within_limits(v.joints)
        eye = v.T_base_cam[:3, 3]
        assert np.linalg.norm(eye - cell.target_mm) == pytest.approx(plan.radius_mm)
        # the optical axis goes through the target
        np.testing.assert_allclose(v.T_base_cam[:3, 2], (cell.target_mm - eye) / plan.radius_mm, atol=1e-12)
        # the joints put the camera where the view wants it
        T_cam = forward_kinematics(v.joints) @ cell.T_flange_cam
        dt, dr = pose_error(T_cam, v.T_base_cam)
        assert dt < 1e-6 and dr < 1e-9
        assert clearance_problem(v.joints, cell) is None


def test_tour_is_shorter_than_the_cap_order() -> None:
    plan = plan_views()
    assert plan.travel_rad > 0 and plan.travel_sum_rad >= plan.travel_rad
    by_sphere = sorted(plan.views, key=lambda v: v.sphere_index)
    naive = 0.0
    current = plan.cell.home_joints
    for v in by_sphere:
        assert v.joints is not None
        naive += float(np.max(np.abs(v.joints - current)))
        current = v.joints
    assert plan.travel_rad < naive


def test_tote_out_of_reach_flags_its_views_with_a_reason() -> None:
    plan = plan_views(Cell(tote_mm=(1200.0, 0.0, -100.0)))
    assert len(plan.views) == VIEWS and not plan.reachable
    assert all(v.joints is None and v.reason and "out of reach" in v.reason for v in plan.views)


def test_far_tote_loses_only_its_far_views() -> None:
    cell = Cell(tote_mm=(550.0, 0.0, -100.0))
    plan = plan_views(cell, radius_mm=400.0)
    lost = [v for v in plan.views if not v.reachable]
    assert 0 < len(lost) < VIEWS
    assert [v.index for v in plan.views[-len(lost) :]] == [v.index for v in lost]  # unreachable ones come last
    for v in lost:
        assert v.reason and "out of reach" in v.reason
        # they are the views beyond the tote, seen from the base: further out than the tote's centre
        assert math.hypot(*v.T_base_cam[:2, 3]) > math.hypot(*cell.target_mm[:2])


def test_low_flange_breaks_clearance() -> None:
    # a tote rim higher than the cameras fly: the low views of a 250 mm stand-off end below rim + margin
    cell = Cell(tote_size_mm=(400.0, 300.0, 400.0))
    plan = plan_views(cell, radius_mm=250.0)
    assert plan.views and not any(v.reachable for v in plan.views if v.elevation_deg < 50)
    reasons = {v.reason for v in plan.views if not v.reachable}
    assert any(r and r.startswith("clearance:") and "tote rim" in r for r in reasons)


def test_bad_radius_is_refused() -> None:
    with pytest.raises(ValueError, match="radius_mm"):
        plan_views(radius_mm=0.0)


def test_a_picture_that_cannot_be_written_leaves_no_part_file(tmp_path: Path) -> None:
    from capture.draw import draw_plan

    target = tmp_path / "taken.png"
    target.mkdir()  # a folder where the picture should go: the rename fails
    with pytest.raises(OSError):
        draw_plan(plan_views(Cell()), target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken.png"]
