"""Renderer and automatic labels on scenes whose answers are known by geometry (pyrender on Mesa EGL)."""

from __future__ import annotations

from pathlib import Path
from unittest.mock import patch

import numpy as np
import pytest
from numpy.typing import NDArray

from labeling.criteria import is_visible_brandname
from synth.annotate import annotate, masks_of
from synth.camera import Camera
from synth.poses import brand_centre, brand_rotation, half_height, resting_pose
from synth.products import PX_PER_MM, DemoProduct, demo_product
from synth.render import Placed, SceneRenderer, disjoint_groups
from synth.scene import ProductShape, SceneSpec, sample_scene
from synth.views import straight_down, view_sphere

TOTE = (400.0, 300.0, 150.0)
CAMERA_HEIGHT = 400.0


def placed(
    product: DemoProduct, facing: str = "up", yaw: float = 0.0, x: float = 0.0, y: float = 0.0, instance: int = 1
) -> Placed:
    region = product.brand_region.as_dict()
    R = brand_rotation(product.shape, region, facing, yaw)
    return Placed(
        instance,
        product.shape,
        product.size_mm,
        product.faces,
        region,
        product.barcode_region.as_dict(),
        resting_pose(product.shape, product.size_mm, R, x, y),
    )


@pytest.fixture(scope="module")
def aurora() -> DemoProduct:
    return demo_product(0)


def render_one(p: Placed):  # type: ignore[no-untyped-def]
    renderer = SceneRenderer([p], TOTE)
    cam = straight_down(CAMERA_HEIGHT)
    frame = renderer.render(cam)
    labels = annotate(renderer, cam, frame.code, [p.instance])
    renderer.close()
    return frame, {label.kind: label for label in labels}


def test_box_seen_straight_down_has_the_projected_brand_area(aurora: DemoProduct) -> None:
    p = placed(aurora)
    frame, labels = render_one(p)
    region = aurora.brand_region
    face = aurora.faces[region.face]
    w_mm = (region.u1 - region.u0) * face.width / PX_PER_MM
    h_mm = (region.v1 - region.v0) * face.height / PX_PER_MM
    top = 2 * half_height(p.shape, p.size_mm, p.T_world_obj[:3, :3])
    scale = 615.0 / (CAMERA_HEIGHT - top)
    expected = w_mm * h_mm * scale**2
    brand = labels["brandname"]
    assert abs(brand.pixels - expected) / expected < 0.02
    assert brand.visible_fraction == pytest.approx(1.0, abs=0.01)
    assert brand.angle_deg is not None and abs(brand.angle_deg) < 1.0 and brand.meets_criterion
    assert frame.colour.shape == (480, 640, 3) and frame.colour[240, 320].sum() > 0


def test_depth_at_the_tote_floor_is_the_camera_height(aurora: DemoProduct) -> None:
    frame, _ = render_one(placed(aurora, x=120))
    assert abs(int(frame.depth_mm[240, 40]) - CAMERA_HEIGHT) <= 1  # floor, left of the box
    assert frame.depth_mm.dtype == np.uint16


def test_brand_face_down_is_invisible_and_not_labelled(aurora: DemoProduct) -> None:
    frame, labels = render_one(placed(aurora, facing="down"))
    assert "object" in labels and "brandname" not in labels
    assert not masks_of(frame.code, 1)["brandname"].any()


@pytest.mark.parametrize(("yaw", "meets"), [(30.0, True), (44.0, True), (46.0, False), (-70.0, False)])
def test_rotating_about_vertical_moves_the_brand_angle(aurora: DemoProduct, yaw: float, meets: bool) -> None:
    _, labels = render_one(placed(aurora, yaw=yaw))
    brand = labels["brandname"]
    assert brand.angle_deg == pytest.approx(yaw, abs=1.5)
    assert brand.meets_criterion is meets


def test_cylinder_brand_up_is_labelled(aurora: DemoProduct) -> None:
    can = demo_product(14)
    _, labels = render_one(placed(can))
    brand = labels["brandname"]
    assert brand.visible_fraction > 0.5 and brand.angle_deg is not None and abs(brand.angle_deg) < 3


def test_same_scene_renders_identically(aurora: DemoProduct) -> None:
    a, _ = render_one(placed(aurora, yaw=12))
    b, _ = render_one(placed(aurora, yaw=12))
    assert (
        np.array_equal(a.colour, b.colour) and np.array_equal(a.depth_mm, b.depth_mm) and np.array_equal(a.code, b.code)
    )


def settled_scene(indices: tuple[int, ...], seed: int, brand_down: float = 0.3) -> tuple[SceneSpec, SceneRenderer]:
    """Demo products ``indices`` dropped and settled in the tote, with a renderer of the scene."""
    products = [demo_product(i) for i in indices]
    shapes = [ProductShape(p.slug, p.shape, p.size_mm, dict(p.brand_region.as_dict())) for p in products]
    spec = sample_scene(shapes, np.random.default_rng(seed), len(indices), TOTE, brand_down=brand_down)
    by_slug = {p.slug: p for p in products}
    objects = [
        Placed(
            o.instance,
            by_slug[o.slug].shape,
            by_slug[o.slug].size_mm,
            by_slug[o.slug].faces,
            by_slug[o.slug].brand_region.as_dict(),
            by_slug[o.slug].barcode_region.as_dict(),
            o.T_world_obj,
        )
        for o in spec.objects
    ]
    return spec, SceneRenderer(objects, TOTE, spec.light_rgb, spec.light_intensity)


def test_preview_of_a_settled_scene_for_the_readme(screenshots: Path) -> None:
    """A settled three-object scene from the view sphere, its labels drawn over it (the README's picture)."""
    from synth.preview import compose

    spec, renderer = settled_scene((0, 14, 5), seed=3)
    assert all(abs(o.T_world_obj[2, 3]) < TOTE[2] for o in spec.objects)  # settled inside the tote
    cam = view_sphere()[47]
    frame = renderer.render(cam)
    labels = annotate(renderer, cam, frame.code, [1, 2, 3])
    renderer.close()
    assert {lb.kind for lb in labels} >= {"object"}
    compose(frame, labels).save(screenshots / "synth-view.png")
    assert (screenshots / "synth-view.png").stat().st_size > 10_000


@pytest.mark.parametrize("index", [14, 15, 16, 17, 18, 19])
def test_code_pass_holds_only_valid_codes_for_every_cylinder(index: int) -> None:
    """Wraps are odd widths: an RGB upload would shear them (OpenGL's 4-byte row alignment) into stray codes."""
    frame, _ = render_one(placed(demo_product(index), yaw=30))
    codes = {tuple(int(v) for v in c) for c in np.unique(frame.code.reshape(-1, 3), axis=0)}
    assert codes <= {(0, 0, 0), (1, 1, 0), (1, 2, 0), (1, 3, 0)}
    assert (1, 1, 0) in codes


def test_a_brand_cut_by_the_image_border_counts_as_partly_hidden(aurora: DemoProduct) -> None:
    """BOP-style: the silhouette alone on an enlarged canvas, so what the border cuts off is not visible."""
    edge_mm = 320 / (615.0 / (CAMERA_HEIGHT - 60))  # the image's right border at the height of the box top
    _, labels = render_one(placed(aurora, x=edge_mm))
    assert 0.4 < labels["brandname"].visible_fraction < 0.6
    assert 0.4 < labels["object"].visible_fraction < 0.6
    _, inside = render_one(placed(aurora))
    assert inside["object"].visible_fraction == pytest.approx(1.0, abs=0.01)


def test_skipping_render_alone_for_unoccluded_instances_changes_no_label() -> None:
    """With the view's depth, instances nothing hides are not rendered alone again: labels must not change."""
    spec, renderer = settled_scene((0, 3, 7, 11, 14, 16, 19), seed=8)
    skipped = compared = 0
    rendered_alone: list[int] = []
    original = renderer.render_alone

    def counting(instances: list[int], cam: Camera) -> dict[int, NDArray[np.uint8]]:
        rendered_alone.extend(instances)
        return original(instances, cam)

    try:
        for cam in view_sphere()[::9]:
            frame = renderer.render(cam)
            instances = [o.instance for o in spec.objects]
            with patch.object(renderer, "render_alone", counting):
                rendered_alone.clear()
                fast = annotate(renderer, cam, frame.code, instances, depth_mm=frame.depth_mm)
                fast_count = len(rendered_alone)
                rendered_alone.clear()
                full = annotate(renderer, cam, frame.code, instances)
                skipped += len(rendered_alone) - fast_count
            assert [(lb.kind, lb.instance, lb.parts, lb.pixels) for lb in fast] == [
                (lb.kind, lb.instance, lb.parts, lb.pixels) for lb in full
            ]
            for a, b in zip(fast, full, strict=True):
                assert abs(a.visible_fraction - b.visible_fraction) < 0.02, (a.kind, a.instance)
                assert a.meets_criterion == b.meets_criterion
                compared += 1
    finally:
        renderer.close()
    assert compared > 20 and skipped > 0


def test_instances_rendered_alone_together_match_each_rendered_by_itself() -> None:
    """Instances whose windows do not overlap share a render-alone pass; the silhouettes must be the same."""
    spec, renderer = settled_scene((0, 3, 7, 11, 14, 16, 19), seed=8)
    instances = [o.instance for o in spec.objects]
    shared = 0
    try:
        for cam in view_sphere()[::6]:
            together = renderer.render_alone(instances, cam)
            for instance in instances:
                alone = renderer.render_alone([instance], cam)[instance]
                assert np.array_equal(together[instance], alone), (instance, cam.T_world_cam[:3, 3])
            big = Camera(cam.fx, cam.fy, cam.cx + 320, cam.cy + 240, 1280, 960, cam.T_world_cam)
            windows = {i: w for i in instances if (w := renderer.window(i, big)) is not None}
            shared += len(windows) - len(disjoint_groups(windows))
    finally:
        renderer.close()
    assert shared > 0  # some views did share passes


def test_disjoint_groups_never_put_overlapping_windows_together() -> None:
    windows = {1: (0, 0, 10, 10), 2: (10, 0, 20, 10), 3: (5, 5, 15, 15), 4: (30, 30, 40, 40), 5: (9, 9, 11, 11)}
    groups = disjoint_groups(windows)
    assert sorted(k for g in groups for k in g) == [1, 2, 3, 4, 5]
    for group in groups:
        for a in group:
            for b in group:
                if a < b:
                    wa, wb = windows[a], windows[b]
                    assert wa[2] <= wb[0] or wb[2] <= wa[0] or wa[3] <= wb[1] or wb[3] <= wa[1], (a, b)
    assert [1, 2, 4] in groups  # touching edges (ends are exclusive) do not overlap


def test_a_scene_rendered_after_another_renders_as_when_fresh(aurora: DemoProduct) -> None:
    """GL contexts are kept from scene to scene; a scene drawn after another must not see its meshes."""
    cam = straight_down(CAMERA_HEIGHT)
    first = SceneRenderer([placed(aurora, yaw=12)], TOTE)
    before = first.render(cam)
    other = SceneRenderer([placed(demo_product(14), x=60), placed(demo_product(3), x=-80, instance=2)], TOTE)
    between = other.render(cam)
    after = first.render(cam)
    first.close()
    other.close()
    assert not np.array_equal(before.colour, between.colour)
    assert np.array_equal(before.colour, after.colour) and np.array_equal(before.code, after.code)
    assert np.array_equal(before.depth_mm, after.depth_mm)


def test_code_pass_holds_each_instance_in_red() -> None:
    """The instance comes from the code material's factor (instance / 255), not the texture: every instance
    must come back as itself."""
    spec, renderer = settled_scene((0, 3, 7, 11, 14, 16, 19), seed=8)
    try:
        frame = renderer.render(view_sphere()[0])
    finally:
        renderer.close()
    reds = set(np.unique(frame.code[..., 0]).tolist())
    assert reds <= {0, *[o.instance for o in spec.objects]} and len(reds) >= 4
    assert set(np.unique(frame.code[..., 1]).tolist()) <= {0, 1, 2, 3}


def test_a_thread_giving_back_its_contexts_leaves_the_others_working(aurora: DemoProduct) -> None:
    """Contexts are per thread and share EGL's display: releasing one thread's must not end another's."""
    import threading

    from synth.gl import release_contexts

    cam = straight_down(CAMERA_HEIGHT)
    renderer = SceneRenderer([placed(aurora)], TOTE)
    before = renderer.render(cam).colour
    elsewhere: list[NDArray[np.uint8]] = []

    def other_thread() -> None:
        mine = SceneRenderer([placed(aurora)], TOTE)
        elsewhere.append(mine.render(cam).colour)
        mine.close()
        release_contexts()

    thread = threading.Thread(target=other_thread)
    thread.start()
    thread.join()
    after = renderer.render(cam).colour
    renderer.close()
    release_contexts()
    again = SceneRenderer([placed(aurora)], TOTE)
    fresh = again.render(cam).colour
    again.close()
    assert np.array_equal(before, elsewhere[0]) and np.array_equal(before, after) and np.array_equal(before, fresh)


@pytest.mark.parametrize("shape_index", [0, 14])  # a box (AURORA) and a cylinder (ORBIT)
def test_brand_names_read_in_the_direction_the_text_was_turned(shape_index: int) -> None:
    """brand_rotation lays the text along world +x and then turns it ``yaw`` counter-clockwise seen from above;
    straight down, image x is world x and image up is world +y, so the reading direction is the yaw itself, and
    it agrees with the brand mask's long side modulo 180° (the long side alone cannot tell 0° from 180°)."""
    product = demo_product(shape_index)
    for yaw in (0.0, 30.0, 90.0, 150.0, 180.0, -120.0):
        _, labels = render_one(placed(product, yaw=yaw))
        brand = labels["brandname"]
        assert brand.reading_deg is not None
        assert abs((brand.reading_deg - yaw + 180.0) % 360.0 - 180.0) < 1.0, (yaw, brand.reading_deg)
        assert brand.angle_deg is not None
        assert abs((brand.reading_deg - brand.angle_deg + 90.0) % 180.0 - 90.0) < 3.0
        assert brand.meets_criterion is (abs(yaw) <= 45.0)  # upside down (180°) fails although it lies level


@pytest.mark.parametrize("tilt_deg", [0.0, 30.0, 70.0])
def test_a_brand_name_turned_away_from_the_camera_counts_as_partly_seen(aurora: DemoProduct, tilt_deg: float) -> None:
    """The paper's "50% or more of the brandname is visible" read as what the camera sees of the face: the
    BOP fraction (nothing hides it here: 1) times the cosine of the face's tilt from the line of sight."""
    p = placed(aurora)
    a = np.radians(tilt_deg)
    # turned about the world x axis through the brand's centre, which stays where it was: near the optical axis
    assert p.brand_region is not None
    R, t = p.T_world_obj[:3, :3], p.T_world_obj[:3, 3]
    centre = np.asarray(R @ brand_centre(p.shape, p.size_mm, p.brand_region)) + t
    turn = np.eye(4)
    turn[:3, :3] = [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]
    turn[:3, 3] = centre - turn[:3, :3] @ centre
    T = turn @ p.T_world_obj
    T[2, 3] += 60.0  # lifted clear of the floor: only the view matters
    renderer = SceneRenderer([Placed(1, p.shape, p.size_mm, p.faces, p.brand_region, p.barcode_region, T)], TOTE)
    cam = straight_down(CAMERA_HEIGHT)
    labels = {lb.kind: lb for lb in annotate(renderer, cam, renderer.render(cam).code, [1])}
    facing = renderer.facing_cos(1, cam)
    renderer.close()
    assert facing == pytest.approx(np.cos(a), abs=0.05)
    assert labels["brandname"].visible_fraction == pytest.approx(np.cos(a), abs=0.05)
    assert labels["object"].visible_fraction == pytest.approx(1.0, abs=0.01)
    assert is_visible_brandname(labels["brandname"].visible_fraction) is (tilt_deg < 60)
