"""Rendering textured products in a tote with pyrender on Mesa EGL: colour, depth (mm) and a code pass.

Frames: world z up, tote floor at z = 0, millimetres. Cameras are given as ``T_world_cam`` in the OpenCV
convention (x right, y down, z forward); pyrender's cameras look down their -z with y up, hence ``GL_FROM_CV``.
The code pass renders without lighting (FLAT) and with nearest-texel sampling: red = instance id (1-based),
green = 1 object surface, 2 brand name, 3 barcode; the tote and the background are 0.
"""

from __future__ import annotations

import os
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Any

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np
from numpy.typing import NDArray
from PIL import Image

np.infty = np.inf  # type: ignore[attr-defined]  # pyrender 0.1.45 still uses the alias numpy 2 removed

import pyrender  # noqa: E402
from OpenGL.GL import (  # noqa: E402
    GL_COLOR_BUFFER_BIT,
    GL_DEPTH_BUFFER_BIT,
    GL_DEPTH_COMPONENT,
    GL_DRAW_FRAMEBUFFER,
    GL_FLOAT,
    GL_MULTISAMPLE,
    GL_NEAREST,
    GL_READ_FRAMEBUFFER,
    GL_RGB,
    GL_SCISSOR_TEST,
    GL_UNSIGNED_BYTE,
    glBindFramebuffer,
    glBlitFramebuffer,
    glDisable,
    glEnable,
    glReadPixels,
    glScissor,
)
from pyrender import renderer as _pyrender_renderer  # noqa: E402
from pyrender.shader_program import ShaderProgramCache  # noqa: E402

SHADERS = Path(__file__).parent / "shaders"  # the look pass's diffuse shader (see mesh.frag there)
GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])
MARGIN = 0.5  # the enlarged canvas of the render-alone passes adds half the image size on every side
WINDOW_PAD_PX = 2  # around a projected bounding box: the rasteriser lights pixels whose centres fall inside
Window = tuple[int, int, int, int]  # x0, y0, x1, y1 in pixels of a canvas, origin top left, ends exclusive
NEAREST = 9728  # GL_NEAREST
CODE_OBJECT, CODE_BRAND, CODE_BARCODE = 1, 2, 3


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics (px) and ``T_world_cam`` (OpenCV axes, mm)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    T_world_cam: NDArray[np.float64]


@dataclass(frozen=True)
class Placed:
    """One product instance: its faces (name → RGB image), regions, size (mm) and ``T_world_obj`` (mm)."""

    instance: int
    shape: str
    size_mm: dict[str, float]
    faces: dict[str, Image.Image]
    brand_region: dict[str, Any] | None
    barcode_region: dict[str, Any] | None
    T_world_obj: NDArray[np.float64]


def enlarged(cam: Camera) -> Camera:
    """The camera on a canvas enlarged by ``MARGIN`` on every side (same pose and focal length)."""
    mx, my = round(cam.width * MARGIN), round(cam.height * MARGIN)
    return Camera(cam.fx, cam.fy, cam.cx + mx, cam.cy + my, cam.width + 2 * mx, cam.height + 2 * my, cam.T_world_cam)


def central_window(cam: Camera) -> Window:
    """Where the view's own canvas lies inside its enlarged canvas."""
    mx, my = round(cam.width * MARGIN), round(cam.height * MARGIN)
    return mx, my, mx + cam.width, my + cam.height


def bounding_corners(shape: str, size_mm: dict[str, float]) -> NDArray[np.float64]:
    """The 8 corners (mm, object frame) of a product's bounding box; a cylinder's axis is its z."""
    if shape == "box":
        half = np.array([size_mm["width"], size_mm["depth"], size_mm["height"]]) / 2
    else:
        half = np.array([size_mm["radius"], size_mm["radius"], size_mm["height"] / 2])
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    return signs * half


def projected_window(corners_world: NDArray[np.float64], cam: Camera) -> Window | None:
    """The pixel box holding everything inside the convex hull of ``corners_world`` (mm) as ``cam`` sees it,
    clipped to the canvas; None when nothing of it is in the image. A point at or behind the camera gives the
    whole canvas (a perspective projection keeps convex hulls convex only in front of the camera)."""
    T_cam_world = np.linalg.inv(cam.T_world_cam)
    pts = corners_world @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    if np.any(pts[:, 2] <= 1.0):
        return 0, 0, cam.width, cam.height
    u = cam.fx * pts[:, 0] / pts[:, 2] + cam.cx
    v = cam.fy * pts[:, 1] / pts[:, 2] + cam.cy
    x0 = max(0, int(np.floor(u.min())) - WINDOW_PAD_PX)
    y0 = max(0, int(np.floor(v.min())) - WINDOW_PAD_PX)
    x1 = min(cam.width, int(np.ceil(u.max())) + WINDOW_PAD_PX)
    y1 = min(cam.height, int(np.ceil(v.max())) + WINDOW_PAD_PX)
    return (x0, y0, x1, y1) if x0 < x1 and y0 < y1 else None


def _quad(corners: NDArray[np.float64]) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.uint32]]:
    """Positions, texture coordinates (u right, v down the image) and triangles of a face from its corners
    in the order top-left, top-right, bottom-right, bottom-left as seen from outside."""
    # pyrender uploads images bottom row first: texture v runs up the image, so the top edge is v = 1.
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], dtype=np.float32)
    return corners.astype(np.float32), uv, np.array([[0, 3, 2], [0, 2, 1]], dtype=np.uint32)


def box_faces(w: float, d: float, h: float) -> dict[str, NDArray[np.float64]]:
    """Corners of each face of a w × d × h box centred at the origin (front = -y, top = +z)."""
    x, y, z = w / 2, d / 2, h / 2
    return {
        "front": np.array([[-x, -y, z], [x, -y, z], [x, -y, -z], [-x, -y, -z]]),
        "back": np.array([[x, y, z], [-x, y, z], [-x, y, -z], [x, y, -z]]),
        "left": np.array([[-x, y, z], [-x, -y, z], [-x, -y, -z], [-x, y, -z]]),
        "right": np.array([[x, -y, z], [x, y, z], [x, y, -z], [x, -y, -z]]),
        "top": np.array([[-x, y, z], [x, y, z], [x, -y, z], [-x, -y, z]]),
        "bottom": np.array([[-x, -y, -z], [x, -y, -z], [x, y, -z], [-x, y, -z]]),
    }


def _material(image: Image.Image | NDArray[np.uint8], nearest: bool) -> pyrender.MetallicRoughnessMaterial:
    rgb = np.asarray(image.convert("RGB") if isinstance(image, Image.Image) else image, dtype=np.uint8)
    # RGBA, not RGB: pyrender uploads with OpenGL's default 4-byte row alignment, so an RGB texture whose row is
    # not a multiple of 4 bytes (a 905 px cylinder wrap) comes out sheared, channels rotating from row to row.
    source = np.dstack([rgb, np.full(rgb.shape[:2], 255, dtype=np.uint8)])
    sampler = pyrender.Sampler(magFilter=NEAREST, minFilter=NEAREST) if nearest else pyrender.Sampler()
    texture = pyrender.Texture(source=source, source_channels="RGBA", sampler=sampler)
    return pyrender.MetallicRoughnessMaterial(
        baseColorTexture=texture, baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=0.8
    )


def _primitive(positions: NDArray[np.float32], uv: NDArray[np.float32], tris: NDArray[np.uint32], material: Any) -> Any:
    a, b, c = positions[tris[:, 0]], positions[tris[:, 1]], positions[tris[:, 2]]
    face_n = np.cross(b - a, c - a)
    normals = np.zeros_like(positions)
    for k in range(3):
        np.add.at(normals, tris[:, k], face_n)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True) + 1e-12
    return pyrender.Primitive(
        positions=positions, normals=normals.astype(np.float32), texcoord_0=uv, indices=tris, material=material
    )


def code_image(
    face: Image.Image, instance: int, regions: list[tuple[dict[str, Any] | None, int]], name: str
) -> NDArray[np.uint8]:
    """A face's code texture: the instance in red, object / brand / barcode in green."""
    h, w = face.height, face.width  # the face's own resolution: region edges land within a quarter millimetre
    code = np.zeros((h, w, 3), dtype=np.uint8)
    code[..., 0] = instance
    code[..., 1] = CODE_OBJECT
    for region, value in regions:
        if region and region["face"] == name:
            rows = slice(round(region["v0"] * h), round(region["v1"] * h))
            cols = slice(round(region["u0"] * w), round(region["u1"] * w))
            code[rows, cols, 1] = value
    return code


def product_meshes(p: Placed) -> tuple[Any, Any]:
    """The textured mesh and the code mesh of a placed product."""
    regions = [(p.brand_region, CODE_BRAND), (p.barcode_region, CODE_BARCODE)]
    look, code = [], []
    if p.shape == "box":
        faces = box_faces(p.size_mm["width"], p.size_mm["depth"], p.size_mm["height"])
        for name, corners in faces.items():
            pos, uv, tris = _quad(corners)
            look.append(_primitive(pos, uv, tris, _material(p.faces[name], nearest=False)))
            code.append(
                _primitive(pos, uv, tris, _material(code_image(p.faces[name], p.instance, regions, name), nearest=True))
            )
    else:
        r, h = p.size_mm["radius"], p.size_mm["height"]
        n = 72
        angles = np.linspace(0.0, 2 * np.pi, n + 1)
        ring = np.stack([r * np.cos(angles), r * np.sin(angles)], axis=1)
        pos = np.concatenate([np.c_[ring, np.full(n + 1, h / 2)], np.c_[ring, np.full(n + 1, -h / 2)]]).astype(
            np.float32
        )
        uv = np.concatenate(
            # top ring at v = 1: pyrender uploads images bottom row first
            [np.c_[angles / (2 * np.pi), np.ones(n + 1)], np.c_[angles / (2 * np.pi), np.zeros(n + 1)]]
        ).astype(np.float32)
        tris = np.array(
            [[i, i + n + 1, i + n + 2] for i in range(n)] + [[i, i + n + 2, i + 1] for i in range(n)], dtype=np.uint32
        )
        look.append(_primitive(pos, uv, tris, _material(p.faces["wrap"], nearest=False)))
        code.append(
            _primitive(pos, uv, tris, _material(code_image(p.faces["wrap"], p.instance, regions, "wrap"), nearest=True))
        )
        for name, z, sign in (("top", h / 2, 1.0), ("bottom", -h / 2, -1.0)):
            cap = np.c_[ring[:-1], np.full(n, z)]
            cpos = np.vstack([[0.0, 0.0, z], cap]).astype(np.float32)
            cuv = np.vstack(
                [[0.5, 0.5], np.c_[0.5 + ring[:-1, 0] / (2 * r), 0.5 + sign * ring[:-1, 1] / (2 * r)]]
            ).astype(np.float32)
            ctris = np.array(
                [[0, 1 + i, 1 + (i + 1) % n] if sign > 0 else [0, 1 + (i + 1) % n, 1 + i] for i in range(n)],
                dtype=np.uint32,
            )
            look.append(_primitive(cpos, cuv, ctris, _material(p.faces[name], nearest=False)))
            code.append(
                _primitive(
                    cpos, cuv, ctris, _material(code_image(p.faces[name], p.instance, regions, name), nearest=True)
                )
            )
    return pyrender.Mesh(look), pyrender.Mesh(code)


def tote_mesh(
    inner_mm: tuple[float, float, float], rgb: tuple[float, float, float] = (0.45, 0.47, 0.5), wall_mm: float = 8.0
) -> Any:
    """An open tote: floor top at z = 0, inner size length × width × height (mm), grey plastic by default."""
    import trimesh

    length, width, height = inner_mm
    parts = [trimesh.creation.box((length + 2 * wall_mm, width + 2 * wall_mm, wall_mm), np.eye(4))]
    parts[0].apply_translation((0, 0, -wall_mm / 2))
    for sx, sy, ex, ey in (
        (1, 0, wall_mm, width + 2 * wall_mm),
        (-1, 0, wall_mm, width + 2 * wall_mm),
        (0, 1, length, wall_mm),
        (0, -1, length, wall_mm),
    ):
        wall = trimesh.creation.box((ex, ey, height))
        wall.apply_translation((sx * (length + wall_mm) / 2, sy * (width + wall_mm) / 2, height / 2))
        parts.append(wall)
    mesh = trimesh.util.concatenate(parts)
    material = pyrender.MetallicRoughnessMaterial(baseColorFactor=[*rgb, 1.0], metallicFactor=0.0, roughnessFactor=0.9)
    return pyrender.Mesh.from_trimesh(mesh, material=material, smooth=False)


def _read_code_window(renderer: Any, scene: Any, flags: Any) -> tuple[NDArray[np.uint8], None]:
    """pyrender's main-framebuffer read for the code passes: colour only (they need no depth, and reading and
    linearising it took most of a code pass's read-back), and only the scissor window the pass drew in."""
    x, y, w, h = renderer.code_window  # GL window coordinates: origin bottom left
    glBindFramebuffer(GL_READ_FRAMEBUFFER, renderer._main_fb_ms)
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, renderer._main_fb)
    glBlitFramebuffer(x, y, x + w, y + h, x, y, x + w, y + h, GL_COLOR_BUFFER_BIT, GL_NEAREST)
    glBindFramebuffer(GL_READ_FRAMEBUFFER, renderer._main_fb)
    buf = glReadPixels(x, y, w, h, GL_RGB, GL_UNSIGNED_BYTE)
    colour = np.frombuffer(buf, dtype=np.uint8).reshape((h, w, 3))
    return np.flip(colour, axis=0), None


def _read_colour_and_depth(renderer: Any, scene: Any, flags: Any) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """pyrender's main-framebuffer read with the depth linearised in one vectorised expression (pyrender's own
    boolean-indexed version costs several ms a view); depth in scene units, 0 where nothing was drawn."""
    width, height = renderer._main_fb_dims
    glBindFramebuffer(GL_READ_FRAMEBUFFER, renderer._main_fb_ms)
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, renderer._main_fb)
    glBlitFramebuffer(0, 0, width, height, 0, 0, width, height, GL_COLOR_BUFFER_BIT, GL_NEAREST)
    glBlitFramebuffer(0, 0, width, height, 0, 0, width, height, GL_DEPTH_BUFFER_BIT, GL_NEAREST)
    glBindFramebuffer(GL_READ_FRAMEBUFFER, renderer._main_fb)
    buf = np.frombuffer(glReadPixels(0, 0, width, height, GL_DEPTH_COMPONENT, GL_FLOAT), dtype=np.float32)
    ndc = 2.0 * buf.reshape((height, width))[::-1] - 1.0
    near, far = scene.main_camera_node.camera.znear, scene.main_camera_node.camera.zfar
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(ndc >= 1.0, 0.0, 2.0 * near * far / (far + near - ndc * (far - near))).astype(np.float32)
    colour = np.frombuffer(glReadPixels(0, 0, width, height, GL_RGB, GL_UNSIGNED_BYTE), dtype=np.uint8)
    return colour.reshape((height, width, 3))[::-1], depth


def _render_codes(offscreen: Any, scene: Any, window: Window) -> NDArray[np.uint8]:
    """A FLAT render without multisampling, so that every pixel holds one code and edges blend none, of the
    canvas's ``window`` only (a scissor: what lies outside is neither cleared, drawn nor read back).

    pyrender turns GL_MULTISAMPLE on for every pass but its segmentation pass (which draws one flat colour per
    node, not textures), and the state outlives the pass; so the FLAT pass runs here with that glEnable turned
    into a glDisable.
    """
    original = _pyrender_renderer.glEnable

    def enable(cap: int) -> None:
        if cap == GL_MULTISAMPLE:
            glDisable(cap)
        else:
            original(cap)

    x0, y0, x1, y1 = window
    gl_window = (x0, offscreen.viewport_height - y1, x1 - x0, y1 - y0)
    offscreen._renderer.code_window = gl_window
    offscreen._platform.make_current()
    glEnable(GL_SCISSOR_TEST)
    glScissor(*gl_window)
    _pyrender_renderer.glEnable = enable
    try:
        code, _ = offscreen.render(scene, flags=pyrender.RenderFlags.FLAT)
    finally:
        _pyrender_renderer.glEnable = original
    return np.ascontiguousarray(code)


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
        self._offscreen: dict[str, Any] = {}

    def _renderer(self, scene: str, width: int, height: int) -> Any:
        # One renderer (GL context) per scene: a pyrender renderer keeps only the last scene's meshes and textures
        # uploaded, so one renderer alternating between the look and code scenes re-uploaded both every pass.
        offscreen = self._offscreen.get(scene)
        if offscreen is None:
            offscreen = self._offscreen[scene] = pyrender.OffscreenRenderer(width, height)
            read = _read_code_window if scene == "code" else _read_colour_and_depth
            offscreen._renderer._read_main_framebuffer = types.MethodType(read, offscreen._renderer)
            if scene == "look":
                offscreen._renderer._program_cache = ShaderProgramCache(shader_dir=str(SHADERS))
        elif (offscreen.viewport_width, offscreen.viewport_height) != (width, height):
            offscreen.viewport_width, offscreen.viewport_height = width, height
        return offscreen

    def _set_camera(self, scene: Any, cam: Camera) -> Any:
        camera = pyrender.IntrinsicsCamera(cam.fx, cam.fy, cam.cx, cam.cy, znear=50.0, zfar=5000.0)
        return scene.add(camera, pose=cam.T_world_cam @ GL_FROM_CV)

    def _codes(self, cam: Camera, window: Window) -> NDArray[np.uint8]:
        """The code pass of ``window`` of the enlarged canvas of ``cam``."""
        big = enlarged(cam)
        node = self._set_camera(self.code, big)
        try:
            return _render_codes(self._renderer("code", big.width, big.height), self.code, window)
        finally:
            self.code.remove_node(node)

    def render(self, cam: Camera) -> Frame:
        node = self._set_camera(self.look, cam)
        for light_node in self.look.light_nodes:
            self.look.set_pose(light_node, cam.T_world_cam @ GL_FROM_CV)
        colour, depth = self._renderer("look", cam.width, cam.height).render(self.look)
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
        # The renderers share EGL's default display and pyrender's delete() terminates it; so the contexts are
        # destroyed first and the display is terminated once, by the last delete().
        from OpenGL.EGL import eglDestroyContext

        renderers = list(self._offscreen.values())
        self._offscreen.clear()
        for offscreen in renderers[:-1]:
            platform = offscreen._platform
            platform.make_current()
            offscreen._renderer.delete()
            eglDestroyContext(platform._egl_display, platform._egl_context)
            platform._egl_context = platform._egl_display = None
        for offscreen in renderers[-1:]:
            offscreen.delete()
