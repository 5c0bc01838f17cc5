from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from labeling.geometry import (
    GeometryError,
    RotatedRect,
    delta_theta,
    min_area_rect,
    polygon_area,
    polygon_bbox,
    polygon_rotated_rect,
    validate_polygon,
    wrap_angle,
)


def rect_points(cx: float, cy: float, w: float, h: float, angle_deg: float) -> list[tuple[float, float]]:
    return RotatedRect(cx, cy, w, h, angle_deg, False).corners()


@pytest.mark.parametrize(
    ("raw", "field", "needle"),
    [
        ([], "polygon", "non-empty"),
        ([[[0, 0], [1, 1]]], "polygon[0]", "at least 3"),
        ([[[0, 0], [10, 0], ["a", 5]]], "polygon[0][2]", "must be a number"),
        ([[[0, 0], [10, 0], [True, 5]]], "polygon[0][2]", "must be a number"),
        ([[[0, 0], [10, 0], [float("nan"), 5]]], "polygon[0][2]", "finite"),
        ([[[0, 0], [10, 0], [float("inf"), 5]]], "polygon[0][2]", "finite"),
        ([[[0, 0], [10, 0], [5, 60]]], "polygon[0][2]", "outside"),
        ([[[0, 0], [10, 0], [-1, 5]]], "polygon[0][2]", "outside"),
        ([[[0, 0], [10, 10], [10, 0], [0, 10]]], "polygon[0]", "intersects itself"),
        ([[[0, 0], [5, 5], [10, 10]]], "polygon[0]", "zero area"),
        ([[[0, 0], [10, 0], [5, 5]], [[1, 1]]], "polygon[1]", "at least 3"),
        ([[[0, 0], [10, 0], [5]]], "polygon[0][2]", "pair"),
    ],
)
def test_validate_polygon_names_field_and_problem(raw: object, field: str, needle: str) -> None:
    with pytest.raises(GeometryError) as info:
        validate_polygon(raw, 64, 48)
    assert info.value.field == field
    assert needle in info.value.message


def test_validate_polygon_accepts_edges_of_image_and_several_parts() -> None:
    parts = validate_polygon([[[0, 0], [64, 0], [64, 48]], [[0, 10], [5, 10], [0, 20]]], 64, 48)
    assert parts[0] == [(0.0, 0.0), (64.0, 0.0), (64.0, 48.0)]
    assert len(parts) == 2


def test_area_and_bbox_of_parts() -> None:
    square = [(10.0, 10.0), (20.0, 10.0), (20.0, 20.0), (10.0, 20.0)]
    other = [(30.0, 5.0), (40.0, 5.0), (40.0, 10.0)]
    assert polygon_area([square]) == pytest.approx(100.0)
    assert polygon_area([square, other]) == pytest.approx(125.0)
    # overlapping parts count once
    assert polygon_area([square, square]) == pytest.approx(100.0)
    assert polygon_bbox([square, other]) == [10.0, 5.0, 30.0, 15.0]


@pytest.mark.parametrize("angle", [-89.0, -60.0, -45.0, -30.0, -1.0, 0.0, 1.0, 30.0, 44.9, 45.0, 60.0, 89.0])
def test_long_side_angle_is_recovered_in_every_branch(angle: float) -> None:
    rect = min_area_rect(rect_points(100, 80, 60, 20, angle))
    assert delta_theta(rect.angle_deg, angle) < 1e-6
    assert -90.0 <= rect.angle_deg < 90.0
    assert rect.width == pytest.approx(60.0)
    assert rect.height == pytest.approx(20.0)
    assert (rect.cx, rect.cy) == pytest.approx((100.0, 80.0))
    assert not rect.near_square


def test_vertical_long_side_wraps_to_minus_90() -> None:
    rect = min_area_rect(rect_points(50, 50, 40, 10, 90.0))
    assert rect.angle_deg == pytest.approx(-90.0)


@pytest.mark.parametrize("angle", [-80.0, -45.0, -10.0, 0.0, 10.0, 45.0, 80.0])
def test_agrees_with_the_installed_opencv_after_long_side_conversion(angle: float) -> None:
    """cv2.minAreaRect's raw angle convention differs across versions; its box, read as long side, must agree."""
    pts = np.array(rect_points(200, 150, 90, 30, angle), dtype=np.float32)
    box = cv2.boxPoints(cv2.minAreaRect(pts))
    edges = [box[(i + 1) % 4] - box[i] for i in range(2)]
    long_edge = max(edges, key=lambda e: float(np.hypot(*e)))
    cv_angle = wrap_angle(math.degrees(math.atan2(-float(long_edge[1]), float(long_edge[0]))))
    assert delta_theta(min_area_rect(pts).angle_deg, cv_angle) < 0.5


def test_near_square_flagged() -> None:
    assert min_area_rect(rect_points(50, 50, 20, 18, 10)).near_square
    assert not min_area_rect(rect_points(50, 50, 30, 18, 10)).near_square


def test_delta_theta_wraps_modulo_180() -> None:
    assert delta_theta(89.0, -89.0) == pytest.approx(2.0)
    assert delta_theta(-90.0, 90.0) == pytest.approx(0.0)
    assert delta_theta(10.0, 100.0) == pytest.approx(90.0)
    assert wrap_angle(90.0) == -90.0
    assert wrap_angle(135.0) == pytest.approx(-45.0)


def test_rotated_rect_of_multi_part_polygon_spans_all_parts() -> None:
    left = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
    right = [(50.0, 0.0), (60.0, 0.0), (60.0, 10.0), (50.0, 10.0)]
    rect = polygon_rotated_rect([left, right])
    assert rect.width == pytest.approx(60.0)
    assert rect.angle_deg == pytest.approx(0.0)


@pytest.mark.parametrize("angle", [30.0, -30.0, 60.0, -60.0, 0.0, -90.0])
def test_collinear_points_give_the_segment_angle_with_its_sign(angle: float) -> None:
    """Fewer than 3 distinct or collinear points: a zero-height rectangle along the segment, its angle counter-
    clockwise on screen (a line rising to the right, y decreasing, is positive)."""
    theta = math.radians(angle)
    ux, uy = math.cos(theta), -math.sin(theta)  # image axes, y down
    points = [(40.0 + t * ux, 50.0 + t * uy) for t in (-20.0, -5.0, 0.0, 20.0)]
    for pts in (points, [points[0], points[-1]]):
        rect = min_area_rect(pts)
        assert rect.angle_deg == pytest.approx(angle, abs=1e-9)
        assert rect.width == pytest.approx(40.0) and rect.height == 0.0 and rect.near_square
        assert (rect.cx, rect.cy) == pytest.approx((40.0, 50.0))


def _all_pairs_area(points: np.ndarray) -> float:
    """The smallest box over every hull edge's direction, by the all-pairs projections (the slow reference)."""
    from labeling.geometry import _convex_hull

    hull = _convex_hull(points)
    edges = np.roll(hull, -1, axis=0) - hull
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    u = edges[lengths > 0] / lengths[lengths > 0, None]
    v = np.stack([-u[:, 1], u[:, 0]], axis=1)
    pu, pv = hull @ u.T, hull @ v.T
    return float(((pu.max(0) - pu.min(0)) * (pv.max(0) - pv.min(0))).min())


def test_rotating_calipers_find_the_all_pairs_minimum() -> None:
    rng = np.random.default_rng(3)
    for trial in range(300):
        points = rng.normal(size=(int(rng.integers(3, 120)), 2)) * rng.uniform(1, 80, 2)
        if trial % 2:
            points = points @ np.array([[1.0, 0.7], [0.1, 1.0]])
        rect = min_area_rect(points)
        assert rect.width * rect.height == pytest.approx(_all_pairs_area(points), rel=1e-9)


def test_a_polygon_with_a_huge_hull_needs_no_quadratic_memory() -> None:
    """200,000 points all on the hull: the all-pairs matrix would be 320 GB; the calipers need a few MB."""
    theta = np.linspace(0, 2 * np.pi, 200_000, endpoint=False)
    rect = min_area_rect(np.c_[np.cos(theta), np.sin(theta)] * 300 + 400)
    assert rect.width == pytest.approx(600, rel=1e-6) and rect.height == pytest.approx(600, rel=1e-6)
    assert rect.near_square
