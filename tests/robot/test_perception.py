"""Perception records, the ground-truth perceiver and the brand-name pose, on depth ray-cast analytically.

The helpers here (a pinhole camera, ray casting against boxes, cylinders and the tote floor, brand-name masks from
texture coordinates) are shared by the other robot tests: real geometry, no renderer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from capture.hardware import Intrinsics
from labeling.masks import mask_polygon, mask_rotated_rect
from labeling.records import LabelRecord
from labeling.vocabulary import LabelKind
from robot.brand_pose import BrandPoseError, brand_pose
from robot.perception import BrandDetection, GroundTruthPerceiver, Perceiver, perception_from_labels
from synth.poses import brand_axes, brand_centre, brand_rotation, resting_pose

INTR = Intrinsics(fx=307.5, fy=307.5, cx=160.0, cy=120.0, width=320, height=240)
BOX_REGION = {"face": "front", "u0": 0.12, "v0": 0.3, "u1": 0.88, "v1": 0.62}
CYLINDER_REGION = {"face": "wrap", "u0": 0.02, "v0": 0.3, "u1": 0.28, "v1": 0.6}


def camera_above(x_mm: float = 0.0, y_mm: float = 0.0, height_mm: float = 600.0, tilt_deg: float = 0.0) -> Any:
    """``T_world_cam`` (OpenCV axes) ``height_mm`` above (x, y), looking down, tilted about world x."""
    T = np.eye(4)
    c, s = math.cos(math.radians(tilt_deg)), math.sin(math.radians(tilt_deg))
    T[:3, :3] = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = (x_mm, y_mm, height_mm)
    return T


@dataclass(frozen=True)
class Thing:
    """A product placed in the scene: shape, size (mm), ``T_world_obj``, brand region."""

    shape: str
    size_mm: dict[str, float]
    T_world_obj: NDArray[np.float64]
    region: dict[str, Any] | None = None


@dataclass(frozen=True)
class Render:
    depth_mm: NDArray[np.uint16]  # whole millimetres, as the SR300 delivers
    depth_exact: NDArray[np.float64]
    instance: NDArray[np.int32]  # 0 floor, else index + 1 into the things
    brand: NDArray[np.bool_]
    T_world_cam: NDArray[np.float64]


def _rays(T_world_cam: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    xs, ys = np.meshgrid(np.arange(INTR.width) + 0.5, np.arange(INTR.height) + 0.5)
    cam = np.stack([(xs - INTR.cx) / INTR.fx, (ys - INTR.cy) / INTR.fy, np.ones_like(xs)], -1).reshape(-1, 3)
    return T_world_cam[:3, 3], cam @ T_world_cam[:3, :3].T  # the ray parameter is the camera-frame depth


def _hit(thing: Thing, o: NDArray[np.float64], d: NDArray[np.float64]) -> tuple[NDArray[np.float64], Any]:
    R, p = thing.T_world_obj[:3, :3], thing.T_world_obj[:3, 3]
    oo, dd = R.T @ (o - p), d @ R
    with np.errstate(divide="ignore", invalid="ignore"):
        if thing.shape == "box":
            half = np.array([thing.size_mm[k] for k in ("width", "depth", "height")]) / 2
            t1, t2 = (-half - oo) / dd, (half - oo) / dd
            near, far = np.nanmax(np.minimum(t1, t2), axis=1), np.nanmin(np.maximum(t1, t2), axis=1)
            t = np.where((far >= near) & (near > 0), near, np.inf)
        else:
            r, h = thing.size_mm["radius"], thing.size_mm["height"] / 2
            a = dd[:, 0] ** 2 + dd[:, 1] ** 2
            b = 2 * (oo[0] * dd[:, 0] + oo[1] * dd[:, 1])
            c = oo[0] ** 2 + oo[1] ** 2 - r**2
            disc = b * b - 4 * a * c
            side = (-b - np.sqrt(np.where(disc >= 0, disc, np.nan))) / (2 * a)
            side = np.where(np.abs(oo[2] + side * dd[:, 2]) <= h, side, np.inf)
            caps = []
            for z in (-h, h):
                tc = (z - oo[2]) / dd[:, 2]
                xy = oo[:2] + tc[:, None] * dd[:, :2]
                caps.append(np.where((xy**2).sum(1) <= r * r, tc, np.inf))
            t = np.fmin(np.fmin(side, caps[0]), caps[1])
            t = np.where(t > 0, t, np.inf)
    return t, oo + np.where(np.isfinite(t), t, 0.0)[:, None] * dd


def _in_brand(thing: Thing, q: NDArray[np.float64]) -> NDArray[np.bool_]:
    region = thing.region
    if region is None:
        return np.zeros(len(q), bool)
    if thing.shape == "box":
        w, d, h = (thing.size_mm[k] for k in ("width", "depth", "height"))
        on_face = np.abs(q[:, 1] + d / 2) < 1e-6
        u, v = (q[:, 0] + w / 2) / w, (h / 2 - q[:, 2]) / h
    else:
        r, h = thing.size_mm["radius"], thing.size_mm["height"]
        on_face = np.abs(np.hypot(q[:, 0], q[:, 1]) - r) < 1e-6
        u, v = (np.arctan2(q[:, 1], q[:, 0]) / (2 * math.pi)) % 1.0, (h / 2 - q[:, 2]) / h
    return np.asarray(on_face & (u >= region["u0"]) & (u <= region["u1"]) & (v >= region["v0"]) & (v <= region["v1"]))


def render(things: list[Thing], T_world_cam: NDArray[np.float64]) -> Render:
    """Depth (camera z, mm) of the things on the floor z = 0, their instance map and the brand-name pixels."""
    o, d = _rays(T_world_cam)
    with np.errstate(divide="ignore"):
        best = np.where(d[:, 2] < 0, -o[2] / d[:, 2], np.inf)
    instance = np.zeros(len(d), np.int32)
    brand = np.zeros(len(d), bool)
    for i, thing in enumerate(things, start=1):
        t, q = _hit(thing, o, d)
        closer = t < best
        best = np.where(closer, t, best)
        instance[closer] = i
        brand = np.where(closer, _in_brand(thing, q), brand)
    shape = (INTR.height, INTR.width)
    exact = np.where(np.isfinite(best), best, 0.0).reshape(shape)
    return Render(np.round(exact).astype(np.uint16), exact, instance.reshape(shape), brand.reshape(shape), T_world_cam)


def true_brand(thing: Thing) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(centre, normal, reading direction) of a thing's brand name in the world, from synth's product geometry."""
    assert thing.region is not None
    n, u, _ = brand_axes(thing.shape, thing.region)
    R, p = thing.T_world_obj[:3, :3], thing.T_world_obj[:3, 3]
    return R @ brand_centre(thing.shape, thing.size_mm, thing.region) + p, R @ n, R @ u


def reading_deg(thing: Thing, T_world_cam: NDArray[np.float64]) -> float:
    """The brand's reading direction in the image, as synth's renderer computes it (its +u axis projected)."""
    centre, _, u = true_brand(thing)
    T_cam_world = np.linalg.inv(T_world_cam)
    ends = np.stack([centre, centre + 5.0 * u]) @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    x, y = INTR.fx * ends[:, 0] / ends[:, 2], INTR.fy * ends[:, 1] / ends[:, 2]
    return math.degrees(math.atan2(-(y[1] - y[0]), x[1] - x[0]))


def brand_up_box(
    size: tuple[float, float, float] = (150.0, 60.0, 95.0), yaw_deg: float = 0.0, x_mm: float = 0.0, y_mm: float = 0.0
) -> Thing:
    s = {"width": size[0], "depth": size[1], "height": size[2]}
    R = brand_rotation("box", BOX_REGION, "up", yaw_deg)
    return Thing("box", s, resting_pose("box", s, R, x_mm, y_mm), BOX_REGION)


def brand_up_cylinder(radius: float = 42.0, height: float = 130.0, yaw_deg: float = 0.0) -> Thing:
    s = {"radius": radius, "height": height}
    R = brand_rotation("cylinder", CYLINDER_REGION, "up", yaw_deg)
    return Thing("cylinder", s, resting_pose("cylinder", s, R, 10.0, -15.0), CYLINDER_REGION)


def detection_of(scene: Render, thing: Thing, slug: str = "demo-aurora") -> BrandDetection:
    rect = mask_rotated_rect(scene.brand)
    assert rect is not None
    return BrandDetection(slug, scene.brand, rect, reading_deg(thing, scene.T_world_cam), 1.0, 1)


def angle_deg(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return math.degrees(math.acos(min(1.0, float(a @ b / np.linalg.norm(a) / np.linalg.norm(b)))))


# --- perception -------------------------------------------------------------------------------------------------


def _labels(scene: Render, fraction: float | None = 1.0, reading: float | None = 30.0) -> list[LabelRecord]:
    return [
        LabelRecord(LabelKind.object, 1, mask_polygon(scene.instance == 1, tolerance_px=0.0)),
        LabelRecord(LabelKind.brandname, 1, mask_polygon(scene.brand, tolerance_px=0.0), fraction, reading),
    ]


def test_ground_truth_perceiver_rasterises_the_labels_into_detections() -> None:
    thing = brand_up_box(yaw_deg=30.0)
    scene = render([thing], camera_above())
    perceiver = GroundTruthPerceiver(_labels(scene), {1: "demo-aurora"})
    assert isinstance(perceiver, Perceiver)
    colour = np.zeros((240, 320, 3), np.uint8)
    seen = perceiver.perceive(colour, scene.depth_mm, INTR)
    (brand,) = seen.brands
    (obj,) = seen.objects
    assert brand.product_slug == "demo-aurora" and brand.instance == 1 and brand.reading_deg == 30.0
    # the polygons outline the pixels: rasterised back they are the same masks
    assert np.count_nonzero(brand.mask ^ scene.brand) <= 0.01 * scene.brand.sum()
    assert np.count_nonzero(obj.mask ^ (scene.instance == 1)) <= 0.01 * (scene.instance == 1).sum()
    assert brand.rect.width > 2 * brand.rect.height
    assert abs((brand.rect.angle_deg - 30.0 + 90) % 180 - 90) < 2.0
    assert seen.brands_of("demo-aurora") == [brand] and seen.object_of(1) is obj and seen.object_of(2) is None


def test_ground_truth_perceiver_drops_brand_names_less_than_half_visible_and_guesses_a_missing_reading() -> None:
    scene = render([brand_up_box(yaw_deg=-20.0)], camera_above())
    hidden = perception_from_labels(_labels(scene, fraction=0.3), {1: "demo-aurora"}, 320, 240)
    assert hidden.brands == () and len(hidden.objects) == 1
    guessed = perception_from_labels(_labels(scene, reading=None), {1: "demo-aurora"}, 320, 240)
    assert abs(guessed.brands[0].reading_deg + 20.0) < 2.0  # the long side's angle


def test_ground_truth_perceiver_takes_a_callable_supplying_the_current_view() -> None:
    scene = render([brand_up_box()], camera_above())
    supplied = [_labels(scene)]
    perceiver = GroundTruthPerceiver(lambda: supplied[-1], {1: "demo-aurora"})
    assert len(perceiver.perceive(np.zeros((240, 320, 3), np.uint8), scene.depth_mm, INTR).brands) == 1
    supplied.append([])
    assert perceiver.perceive(np.zeros((240, 320, 3), np.uint8), scene.depth_mm, INTR).brands == ()


def test_perception_refuses_bad_input_naming_the_field() -> None:
    scene = render([brand_up_box()], camera_above())
    with pytest.raises(ValueError, match=r"labels\[1\]\.instance"):
        perception_from_labels(_labels(scene), {}, 320, 240)
    perceiver = GroundTruthPerceiver(_labels(scene), {1: "demo-aurora"})
    with pytest.raises(ValueError, match="colour"):
        perceiver.perceive(np.zeros((240, 321, 3), np.uint8), scene.depth_mm, INTR)
    with pytest.raises(ValueError, match="depth_mm"):
        perceiver.perceive(np.zeros((240, 320, 3), np.uint8), scene.depth_mm[:10], INTR)
    rect = mask_rotated_rect(scene.brand)
    assert rect is not None
    with pytest.raises(ValueError, match="mask"):
        BrandDetection("demo-aurora", scene.brand.astype(np.uint8), rect, 0.0, 1.0)
    with pytest.raises(ValueError, match="score"):
        BrandDetection("demo-aurora", scene.brand, rect, 0.0, 1.5)


# --- brand pose -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("yaw", "camera"),
    [
        (0.0, camera_above()),
        (35.0, camera_above(60.0, -40.0, 620.0, tilt_deg=12.0)),
        (200.0, camera_above(-30.0, 20.0, 560.0, tilt_deg=-18.0)),  # upside down in the image
    ],
)
def test_brand_pose_of_a_box_recovers_normal_reading_and_centre(yaw: float, camera: NDArray[np.float64]) -> None:
    thing = brand_up_box(yaw_deg=yaw, x_mm=20.0, y_mm=10.0)
    scene = render([thing], camera)
    pose = brand_pose(detection_of(scene, thing), scene.depth_mm, INTR, camera)
    centre, normal, reading = true_brand(thing)
    T = pose.T_world_brand
    assert angle_deg(T[:3, 2], normal) <= 3.0
    assert angle_deg(T[:3, 0], reading) <= 3.0
    assert np.linalg.norm(T[:3, 3] - centre) <= 3.0
    np.testing.assert_allclose(T[:3, 1], np.cross(T[:3, 2], T[:3, 0]), atol=1e-9)  # y = z × x
    assert pose.residual_mm < 1.0 and pose.inlier_fraction > 0.9  # a flat face: whole-mm steps only
    assert not pose.cut_by_border


def test_brand_pose_says_when_the_image_border_cuts_the_brand_name() -> None:
    thing = brand_up_box(x_mm=290.0)  # half of it beyond the image's right edge
    scene = render([thing], camera_above())
    pose = brand_pose(detection_of(scene, thing), scene.depth_mm, INTR, camera_above())
    assert pose.cut_by_border
    assert angle_deg(pose.normal_world, true_brand(thing)[1]) <= 3.0  # the normal is still right


def test_brand_pose_of_a_lying_cylinder_is_the_surface_at_the_label_centre() -> None:
    thing = brand_up_cylinder(yaw_deg=25.0)
    camera = camera_above(20.0, 0.0, 600.0, tilt_deg=8.0)
    scene = render([thing], camera)
    pose = brand_pose(detection_of(scene, thing, "demo-quasar"), scene.depth_mm, INTR, camera)
    centre, normal, reading = true_brand(thing)
    assert angle_deg(pose.normal_world, normal) <= 3.0
    assert angle_deg(pose.reading_world, reading) <= 3.0
    assert np.linalg.norm(pose.T_world_brand[:3, 3] - centre) <= 3.0
    box = brand_up_box()
    box_scene = render([box], camera)
    flat = brand_pose(detection_of(box_scene, box), box_scene.depth_mm, INTR, camera)
    assert pose.residual_mm > flat.residual_mm  # the curved label fits its plane worse


def test_brand_pose_ignores_a_neighbour_inside_the_mask() -> None:
    """A detection whose mask runs over an object in front (segmentation bleeding) still finds the face."""
    thing = brand_up_box(yaw_deg=10.0)
    size = {"width": 12.0, "depth": 12.0, "height": 140.0}
    pen = Thing("box", size, resting_pose("box", size, np.eye(3), 30.0, 0.0))
    camera = camera_above()
    scene = render([thing, pen], camera)
    bleeding = scene.brand | ((scene.instance == 2) & (np.abs(np.arange(320) - 160 - 30 * 307.5 / 600) < 30)[None])
    rect = mask_rotated_rect(bleeding)
    assert rect is not None and (bleeding & (scene.instance == 2)).sum() > 50
    detection = BrandDetection("demo-aurora", bleeding, rect, reading_deg(thing, camera), 0.8)
    pose = brand_pose(detection, scene.depth_mm, INTR, camera)
    _, normal, _ = true_brand(thing)
    assert angle_deg(pose.normal_world, normal) <= 3.0
    assert pose.inlier_fraction < 0.95


def test_brand_pose_refuses_a_mask_without_depth() -> None:
    thing = brand_up_box()
    scene = render([thing], camera_above())
    with pytest.raises(BrandPoseError, match="depth_mm"):
        brand_pose(detection_of(scene, thing), np.zeros_like(scene.depth_mm), INTR, camera_above())
    with pytest.raises(ValueError, match="T_world_cam"):
        brand_pose(detection_of(scene, thing), scene.depth_mm, INTR, np.eye(3))
