"""Rendering textured products in a tote: colour, depth (mm) and code passes, from many cameras.

The code pass renders without lighting (FLAT) and with nearest-texel sampling: red = instance id (1-based),
green = 1 object surface, 2 brand name, 3 barcode; the tote and the background are 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from labeling.criteria import wrap_reading
from synth.camera import Camera, Window, central_window, enlarged, projected_window
from synth.gl import GL_FROM_CV, context, forget_scene, pyrender, render_codes
from synth.meshes import Placed, bounding_corners, product_meshes, tote_mesh
from synth.poses import brand_axes, brand_centre

READING_STEP_MM = 5.0  # along the baseline: short enough that perspective bends nothing, long enough to resolve

__all__ = ["Camera", "Frame", "Placed", "SceneRenderer"]


def disjoint_groups(windows: dict[int, Window]) -> list[list[int]]:
    """The keys of ``windows`` in groups whose windows overlap pairwise nowhere (first fit, in key order)."""
    groups: list[list[int]] = []
    for key in sorted(windows):
        x0, y0, x1, y1 = windows[key]
        for group in groups:
            if all(x1 <= w[0] or w[2] <= x0 or y1 <= w[1] or w[3] <= y0 for w in (windows[k] for k in group)):
                group.append(key)
                break
        else:
            groups.append([key])
    return groups


@dataclass(frozen=True)
class Frame:
    colour: NDArray[np.uint8]  # (h, w, 3)
    depth_mm: NDArray[np.uint16]  # (h, w), 0 where nothing
    code: NDArray[np.uint8]  # (h, w, 3)


class SceneRenderer:
    """One pyrender scene of a tote and placed products, rendered from many cameras.

    The code passes draw on the enlarged canvas of the view's camera (see :func:`enlarged`), scissored to the
    window they need: the view's own canvas for the code image, an instance's projected bounding box for its
    render-alone pass. One framebuffer size serves both, so no pass re-allocates one, and a pass costs what its
    window holds rather than the whole canvas.
    """

    def __init__(
        self,
        placed: list[Placed],
        tote_mm: tuple[float, float, float],
        light_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0),
        light_intensity: float = 3.0,
    ) -> None:
        self.look = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 1.0], ambient_light=[0.35 * c for c in light_rgb])
        self.code = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 1.0], ambient_light=[1.0, 1.0, 1.0])
        self.look.add(tote_mesh(tote_mm))
        self.code_nodes: dict[int, Any] = {}
        self._look_nodes: dict[int, Any] = {}
        self._placed = {p.instance: p for p in placed}
        self._tote_node = self.code.add(tote_mesh(tote_mm, rgb=(0.0, 0.0, 0.0)))  # code 0: occludes, labels nothing
        self._corners: dict[int, NDArray[np.float64]] = {}
        # each brand name's centre, reading direction (the texture's +u at the centre) and outward normal, world
        # frame, mm
        self._baselines: dict[int, tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]] = {}
        for p in placed:
            look, code = product_meshes(p)
            self._look_nodes[p.instance] = self.look.add(look, pose=p.T_world_obj)
            self.code_nodes[p.instance] = self.code.add(code, pose=p.T_world_obj)
            self._place(p.instance, p.T_world_obj)
        self.light = pyrender.DirectionalLight(color=np.asarray(light_rgb), intensity=light_intensity)
        self.look.add(self.light, pose=np.eye(4))

    def _place(self, instance: int, T_world_obj: NDArray[np.float64]) -> None:
        p = self._placed[instance]
        R, t = T_world_obj[:3, :3], T_world_obj[:3, 3]
        self._corners[instance] = bounding_corners(p.shape, p.size_mm) @ R.T + t
        if p.brand_region:
            centre = R @ brand_centre(p.shape, p.size_mm, p.brand_region) + t
            n, u, _ = brand_axes(p.shape, p.brand_region)
            self._baselines[instance] = (centre, R @ u, R @ n)

    def set_pose(self, instance: int, T_world_obj: NDArray[np.float64]) -> None:
        """Move a placed product to ``T_world_obj`` (mm, world frame): what a robot cell does between views. The
        meshes stay on the GPU; only their poses change."""
        if instance not in self._placed:
            raise KeyError(f"instance: {instance} is not in this scene")
        T = np.asarray(T_world_obj, np.float64)
        self.look.set_pose(self._look_nodes[instance], T)
        self.code.set_pose(self.code_nodes[instance], T)
        self._place(instance, T)

    def _set_camera(self, scene: Any, cam: Camera) -> None:
        # One camera node per scene, moved from view to view: adding and removing a node every pass cost more.
        camera = pyrender.IntrinsicsCamera(cam.fx, cam.fy, cam.cx, cam.cy, znear=50.0, zfar=5000.0)
        pose = cam.T_world_cam @ GL_FROM_CV
        if scene.main_camera_node is None:
            scene.add(camera, pose=pose)
        else:
            scene.main_camera_node.camera = camera
            scene.set_pose(scene.main_camera_node, pose)

    def _codes(self, cam: Camera, window: Window) -> NDArray[np.uint8]:
        """The code pass of ``window`` of the enlarged canvas of ``cam``."""
        big = enlarged(cam)
        self._set_camera(self.code, big)
        return render_codes(context("code", big.width, big.height), self.code, window)

    def render(self, cam: Camera) -> Frame:
        """The view's colour (lit by a light at the camera), depth (mm along the optical axis) and code image."""
        self._set_camera(self.look, cam)
        for light_node in self.look.light_nodes:
            self.look.set_pose(light_node, cam.T_world_cam @ GL_FROM_CV)
        colour, depth = context("look", cam.width, cam.height).render(self.look)
        code = self._codes(cam, central_window(cam))
        return Frame(np.ascontiguousarray(colour), np.round(depth).astype(np.uint16), code)

    def window(self, instance: int, cam: Camera) -> Window | None:
        """The pixel box of ``cam``'s canvas that holds all of the instance's silhouette (None: off the image)."""
        return projected_window(self._corners[instance], cam)

    def reading_deg(self, instance: int, cam: Camera) -> float | None:
        """The direction in which the instance's brand name reads in ``cam``'s image: the texture's +u axis (the
        text's baseline, left to right) at the brand's centre, projected; degrees in (-180, 180], counter-clockwise
        from the image's +x axis with y up. None when the product has no brand region or it is behind the camera."""
        if instance not in self._baselines:
            return None
        centre, u, _ = self._baselines[instance]
        T_cam_world = np.linalg.inv(cam.T_world_cam)
        ends = np.stack([centre, centre + READING_STEP_MM * u]) @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
        if np.any(ends[:, 2] <= 1.0):
            return None
        x = cam.fx * ends[:, 0] / ends[:, 2]
        y = cam.fy * ends[:, 1] / ends[:, 2]
        return wrap_reading(math.degrees(math.atan2(-(y[1] - y[0]), x[1] - x[0])))

    def facing_cos(self, instance: int, cam: Camera) -> float | None:
        """How squarely the instance's brand name faces ``cam``: the cosine of the angle between its outward normal
        at its centre and the line from there to the camera centre (1 head-on, 0 edge-on, below 0 facing away).
        None when the product has no brand region."""
        if instance not in self._baselines:
            return None
        centre, _, n = self._baselines[instance]
        to_camera = cam.T_world_cam[:3, 3] - centre
        distance = float(np.linalg.norm(to_camera))
        return float(n @ to_camera / distance) if distance > 0 else 0.0

    def render_alone(self, instances: Sequence[int], cam: Camera) -> dict[int, NDArray[np.uint8]]:
        """Each instance's code pass with everything else hidden, on the enlarged canvas (BOP-style: what the
        view's border cuts off still counts), cropped to the instance's window there; (0, 0, 3) when off it.

        Instances whose windows do not overlap share a pass: nothing of one can hide any of the other, so the
        pass gives each its silhouette alone, and a pass costs mostly its fixed overhead.
        """
        big = enlarged(cam)
        windows = {i: w for i in instances if (w := self.window(i, big)) is not None}
        out = {i: np.zeros((0, 0, 3), dtype=np.uint8) for i in instances if i not in windows}
        self._tote_node.mesh.is_visible = False
        try:
            for group in disjoint_groups(windows):
                for i, node in self.code_nodes.items():
                    node.mesh.is_visible = i in group
                x0, y0 = min(windows[i][0] for i in group), min(windows[i][1] for i in group)
                x1, y1 = max(windows[i][2] for i in group), max(windows[i][3] for i in group)
                code = self._codes(cam, (x0, y0, x1, y1))
                for i in group:
                    wx0, wy0, wx1, wy1 = windows[i]
                    out[i] = code[wy0 - y0 : wy1 - y0, wx0 - x0 : wx1 - x0]
        finally:
            self._tote_node.mesh.is_visible = True
            for node in self.code_nodes.values():
                node.mesh.is_visible = True
        return out

    def close(self) -> None:
        """Free the GL copies of this scene's meshes and textures (the thread's contexts stay for the next)."""
        forget_scene([self.look, self.code])
