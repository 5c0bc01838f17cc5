"""pyrender on Mesa EGL, and what textpnp changes in it: per-thread GL contexts kept from scene to scene,
a diffuse shader for the look pass, single-sample scissored code passes, and read-backs of only what is needed.

pyrender's cameras look down their -z with y up; the OpenCV cameras of :mod:`synth.camera` map through
``GL_FROM_CV``.
"""

from __future__ import annotations

import ctypes
import os
import threading
import types
from pathlib import Path
from typing import Any

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np
from numpy.typing import NDArray

np.infty = np.inf  # type: ignore[attr-defined]  # pyrender 0.1.45 still uses the alias numpy 2 removed

import pyrender  # noqa: E402
from OpenGL.GL import (  # noqa: E402
    GL_COLOR_ATTACHMENT0,
    GL_COLOR_BUFFER_BIT,
    GL_DEPTH_ATTACHMENT,
    GL_DEPTH_BUFFER_BIT,
    GL_DEPTH_COMPONENT,
    GL_DEPTH_COMPONENT24,
    GL_DRAW_FRAMEBUFFER,
    GL_FLOAT,
    GL_NEAREST,
    GL_PACK_ALIGNMENT,
    GL_READ_FRAMEBUFFER,
    GL_RENDERBUFFER,
    GL_RGB,
    GL_RGBA,
    GL_SCISSOR_TEST,
    GL_UNSIGNED_BYTE,
    glBindFramebuffer,
    glBindRenderbuffer,
    glBlitFramebuffer,
    glEnable,
    glFramebufferRenderbuffer,
    glGenFramebuffers,
    glGenRenderbuffers,
    glPixelStorei,
    glRenderbufferStorage,
    glScissor,
)
from OpenGL.raw.GL.VERSION.GL_1_0 import glReadPixels as _raw_read_pixels  # noqa: E402, N813
from pyrender.shader_program import ShaderProgramCache  # noqa: E402

from synth.camera import Window  # noqa: E402

__all__ = ["GL_FROM_CV", "context", "forget_scene", "pyrender", "release_contexts", "render_codes"]

SHADERS = Path(__file__).parent / "shaders"  # the look pass's diffuse shader (see mesh.frag there)
GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])


def _single_sample_framebuffer(renderer: Any) -> None:
    """pyrender's main framebuffer for the code passes, with one sample a pixel instead of four.

    Codes must not blend at edges, so these passes never multisample; a four-sample buffer only cost a resolve
    blit of four times the pixels before every read. pyrender draws into ``_main_fb_ms`` and reads ``_main_fb``:
    here both are the one single-sample framebuffer.
    """
    if renderer._main_fb is not None and renderer._main_fb_dims == (renderer.viewport_width, renderer.viewport_height):
        return
    renderer._delete_main_framebuffer()
    width, height = renderer.viewport_width, renderer.viewport_height
    colour, depth = glGenRenderbuffers(2)
    glBindRenderbuffer(GL_RENDERBUFFER, colour)
    glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA, width, height)
    glBindRenderbuffer(GL_RENDERBUFFER, depth)
    glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, width, height)
    framebuffer = glGenFramebuffers(1)
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, framebuffer)
    glFramebufferRenderbuffer(GL_DRAW_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, colour)
    glFramebufferRenderbuffer(GL_DRAW_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, depth)
    renderer._main_fb = renderer._main_fb_ms = framebuffer
    renderer._main_cb = renderer._main_cb_ms = colour
    renderer._main_db = renderer._main_db_ms = depth
    renderer._main_fb_dims = (width, height)


def _read_code_window(renderer: Any, scene: Any, flags: Any) -> tuple[NDArray[np.uint8], None]:
    """pyrender's main-framebuffer read for the code passes: colour only (they need no depth, and reading and
    linearising it took most of a code pass's read-back), and only the scissor window the pass drew in."""
    x, y, w, h = renderer.code_window  # GL window coordinates: origin bottom left
    glBindFramebuffer(GL_READ_FRAMEBUFFER, renderer._main_fb)
    colour = np.empty((h, w, 3), dtype=np.uint8)
    _read_into(x, y, colour, GL_RGB, GL_UNSIGNED_BYTE)
    return colour[::-1], None


def _read_into(x: int, y: int, out: NDArray[Any], fmt: int, kind: int) -> None:
    """glReadPixels straight into ``out`` (rows bottom first): PyOpenGL's wrapper allocated and copied a
    buffer of its own every call, about a millisecond and a half a read."""
    glPixelStorei(GL_PACK_ALIGNMENT, 1)
    _raw_read_pixels(x, y, out.shape[1], out.shape[0], fmt, kind, out.ctypes.data_as(ctypes.c_void_p))


def _read_colour_and_depth(renderer: Any, scene: Any, flags: Any) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """pyrender's main-framebuffer read with the depth linearised in one vectorised expression (pyrender's own
    boolean-indexed version costs several ms a view); depth in scene units, 0 where nothing was drawn."""
    width, height = renderer._main_fb_dims
    glBindFramebuffer(GL_READ_FRAMEBUFFER, renderer._main_fb_ms)
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, renderer._main_fb)
    glBlitFramebuffer(0, 0, width, height, 0, 0, width, height, GL_COLOR_BUFFER_BIT, GL_NEAREST)
    glBlitFramebuffer(0, 0, width, height, 0, 0, width, height, GL_DEPTH_BUFFER_BIT, GL_NEAREST)
    glBindFramebuffer(GL_READ_FRAMEBUFFER, renderer._main_fb)
    buf = np.empty((height, width), dtype=np.float32)
    _read_into(0, 0, buf, GL_DEPTH_COMPONENT, GL_FLOAT)
    ndc = 2.0 * buf[::-1] - 1.0
    near, far = scene.main_camera_node.camera.znear, scene.main_camera_node.camera.zfar
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(ndc >= 1.0, 0.0, 2.0 * near * far / (far + near - ndc * (far - near))).astype(np.float32)
    colour = np.empty((height, width, 3), dtype=np.uint8)
    _read_into(0, 0, colour, GL_RGB, GL_UNSIGNED_BYTE)
    return colour[::-1], depth


def render_codes(offscreen: Any, scene: Any, window: Window) -> NDArray[np.uint8]:
    """A FLAT render into a single-sample framebuffer, so that every pixel holds one code and edges blend none,
    of the canvas's ``window`` only (a scissor: what lies outside is neither cleared, drawn nor read back)."""
    x0, y0, x1, y1 = window
    gl_window = (x0, offscreen.viewport_height - y1, x1 - x0, y1 - y0)
    offscreen._renderer.code_window = gl_window
    offscreen._platform.make_current()
    glEnable(GL_SCISSOR_TEST)
    glScissor(*gl_window)
    code, _ = offscreen.render(scene, flags=pyrender.RenderFlags.FLAT)
    return np.ascontiguousarray(code)


class _Contexts(threading.local):
    """This thread's offscreen renderers, one per pass kind ("look", "code")."""

    def __init__(self) -> None:
        self.offscreen: dict[str, Any] = {}


_contexts = _Contexts()


def context(kind: str, width: int, height: int) -> Any:
    """This thread's pyrender offscreen renderer for ``kind`` ("look" or "code"), sized width × height px.

    Kept from scene to scene: a fresh GL context compiled its shaders again (llvmpipe's JIT) and cost about
    as much as rendering six views. One per kind, because a pyrender renderer keeps only the last scene's meshes
    and textures uploaded, so one renderer alternating between the look and code scenes re-uploaded both every
    pass. One per thread, because a GL context is current in one thread at a time.
    """
    offscreen = _contexts.offscreen.get(kind)
    if offscreen is None:
        offscreen = _contexts.offscreen[kind] = pyrender.OffscreenRenderer(width, height)
        renderer = offscreen._renderer
        if kind == "code":
            renderer._configure_main_framebuffer = types.MethodType(_single_sample_framebuffer, renderer)
            renderer._read_main_framebuffer = types.MethodType(_read_code_window, renderer)
        else:
            renderer._read_main_framebuffer = types.MethodType(_read_colour_and_depth, renderer)
            renderer._program_cache = ShaderProgramCache(shader_dir=str(SHADERS))
    elif (offscreen.viewport_width, offscreen.viewport_height) != (width, height):
        offscreen.viewport_width, offscreen.viewport_height = width, height
    return offscreen


def forget_scene(scenes: list[Any]) -> None:
    """Free what this thread's renderers hold of ``scenes`` (their meshes and textures), keeping the contexts."""
    for offscreen in _contexts.offscreen.values():
        renderer = offscreen._renderer
        held = {mesh for scene in scenes for mesh in scene.meshes}
        if not renderer._meshes & held:
            continue
        offscreen._platform.make_current()
        for mesh in renderer._meshes:
            for primitive in mesh.primitives:
                primitive.delete()
        for texture in renderer._mesh_textures:
            texture.delete()
        renderer._meshes, renderer._mesh_textures = set(), set()
        offscreen._platform.make_uncurrent()


def release_contexts() -> None:
    """Destroy this thread's GL contexts (a later render makes new ones)."""
    # Not pyrender's delete(): it also terminates EGL's default display, which every thread's contexts share.
    from OpenGL.EGL import eglDestroyContext

    renderers = list(_contexts.offscreen.values())
    _contexts.offscreen.clear()
    for offscreen in renderers:
        platform = offscreen._platform
        platform.make_current()
        offscreen._renderer.delete()
        platform.make_uncurrent()
        eglDestroyContext(platform._egl_display, platform._egl_context)
        platform._egl_context = platform._egl_display = None
