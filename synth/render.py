"""Rendering textured products in a tote: colour, depth (mm) and code passes, from many cameras.

The code pass renders without lighting (FLAT) and with nearest-texel sampling: red = instance id (1-based),
green = 1 object surface, 2 brand name, 3 barcode; the tote and the background are 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from synth.camera import Camera, Window, central_window, enlarged, projected_window
from synth.gl import GL_FROM_CV, context, forget_scene, pyrender, render_codes
from synth.meshes import Placed, bounding_corners, product_meshes, tote_mesh

__all__ = ["Camera", "Frame", "Placed", "SceneRenderer"]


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
        self.code.add(tote_mesh(tote_mm, rgb=(0.0, 0.0, 0.0)), name="tote")  # code 0: occludes, labels nothing
        self._corners: dict[int, NDArray[np.float64]] = {}
        for p in placed:
            look, code = product_meshes(p)
            self.look.add(look, pose=p.T_world_obj)
            self.code_nodes[p.instance] = self.code.add(code, pose=p.T_world_obj)
            corners = bounding_corners(p.shape, p.size_mm)
            self._corners[p.instance] = corners @ p.T_world_obj[:3, :3].T + p.T_world_obj[:3, 3]
        self.light = pyrender.DirectionalLight(color=np.asarray(light_rgb), intensity=light_intensity)
        self.look.add(self.light, pose=np.eye(4))

    def _set_camera(self, scene: Any, cam: Camera) -> Any:
        camera = pyrender.IntrinsicsCamera(cam.fx, cam.fy, cam.cx, cam.cy, znear=50.0, zfar=5000.0)
        return scene.add(camera, pose=cam.T_world_cam @ GL_FROM_CV)

    def _codes(self, cam: Camera, window: Window) -> NDArray[np.uint8]:
        """The code pass of ``window`` of the enlarged canvas of ``cam``."""
        big = enlarged(cam)
        node = self._set_camera(self.code, big)
        try:
            return render_codes(context("code", big.width, big.height), self.code, window)
        finally:
            self.code.remove_node(node)

    def render(self, cam: Camera) -> Frame:
        node = self._set_camera(self.look, cam)
        for light_node in self.look.light_nodes:
            self.look.set_pose(light_node, cam.T_world_cam @ GL_FROM_CV)
        colour, depth = context("look", cam.width, cam.height).render(self.look)
        self.look.remove_node(node)
        code = self._codes(cam, central_window(cam))
        return Frame(np.ascontiguousarray(colour), np.round(depth).astype(np.uint16), code)

    def window(self, instance: int, cam: Camera) -> Window | None:
        """The pixel box of ``cam``'s canvas that holds all of the instance's silhouette (None: off the image)."""
        return projected_window(self._corners[instance], cam)

    def render_alone(self, instance: int, cam: Camera) -> NDArray[np.uint8]:
        """The code pass of one instance with everything else hidden, on the enlarged canvas (BOP-style: what
        the view's border cuts off still counts), cropped to the instance's window there."""
        big = enlarged(cam)
        window = self.window(instance, big)
        if window is None:
            return np.zeros((0, 0, 3), dtype=np.uint8)
        hidden = [n for i, n in self.code_nodes.items() if i != instance]
        tote = [n for n in self.code.mesh_nodes if n.name == "tote"]
        for n in hidden + tote:
            n.mesh.is_visible = False
        try:
            return self._codes(cam, window)
        finally:
            for n in hidden + tote:
                n.mesh.is_visible = True

    def close(self) -> None:
        """Free the GL copies of this scene's meshes and textures (the thread's contexts stay for the next)."""
        forget_scene([self.look, self.code])
