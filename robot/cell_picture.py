"""A picture of the simulated cell on demand: MuJoCo's offscreen renderer on Mesa EGL (llvmpipe), no display needed.

This module makes its own EGL context with ``mujoco.egl`` (so ``MUJOCO_GL`` is neither needed nor set: exported, it
would make every later ``import mujoco`` in this process's children pick the EGL backend). PyOpenGL 3.1.0 (the
version pyrender needs) lacks the ``EGLDeviceEXT`` type mujoco's EGL module asks for; it is an opaque pointer, and is
added when this module is imported. (With ``MUJOCO_GL=egl`` exported and PyOpenGL 3.1.0, a plain ``import mujoco``
fails on that missing type: leave ``MUJOCO_GL`` unset.)
"""

from __future__ import annotations

import ctypes
import os
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def _patch_pyopengl_egl() -> None:
    """Give PyOpenGL's EGL module the ``EGLDeviceEXT`` type (``typedef void *EGLDeviceEXT``, EGL_EXT_device_base)
    that mujoco's EGL module needs: without it, ``import mujoco`` itself fails once ``MUJOCO_GL=egl`` is set."""
    try:
        from OpenGL import EGL
    except ImportError:  # no libEGL: mujoco's import reports that itself
        return
    if not hasattr(EGL, "EGLDeviceEXT"):
        EGL.EGLDeviceEXT = ctypes.c_void_p


_patch_pyopengl_egl()

import numpy as np  # noqa: E402  (after the patch: numpy is harmless, but keep mujoco-importing code below it)
from numpy.typing import NDArray  # noqa: E402

if TYPE_CHECKING:
    from robot.sim_cell import SimCell

CAMERAS = ("overview", "fixed", "wrist", "shelf")
_local = threading.local()


def _egl_context(width: int, height: int) -> Any:
    """One EGL context per thread, kept (creating one costs tens of ms)."""
    ctx = getattr(_local, "ctx", None)
    if ctx is None:
        from mujoco.egl import GLContext

        ctx = GLContext(width, height)
        _local.ctx = ctx
    ctx.make_current()
    return ctx


def cell_picture(cell: SimCell, width: int = 640, height: int = 480, camera: str = "overview") -> NDArray[np.uint8]:
    """An RGB picture (``height`` × ``width`` × 3, ``uint8``) of the cell as it stands now, from ``camera``:
    "overview" (the whole cell from a corner), "fixed" (the camera above the cluttered tote), "wrist" (the SR300
    on the UR5) or "shelf" (the bins, from in front). The arms' links are posed from their joints first."""
    import mujoco

    if camera not in CAMERAS:
        raise ValueError(f"camera: one of {CAMERAS}, got {camera!r}")
    m = cell.model
    if not (0 < width <= m.vis.global_.offwidth and 0 < height <= m.vis.global_.offheight):
        raise ValueError(
            f"width, height: at most {m.vis.global_.offwidth} × {m.vis.global_.offheight} px, got {width} × {height}"
        )
    cell.pose_arm_links()
    _egl_context(m.vis.global_.offwidth, m.vis.global_.offheight)
    key = (id(m), width, height)
    cache = getattr(_local, "render", None)
    if cache is None or cache[0] != key:
        if cache is not None:
            cache[2].free()
        scene = mujoco.MjvScene(m, maxgeom=2000)
        context = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, context)
        cache = (key, scene, context, m)  # the model is kept so its id stays unique while cached
        _local.render = cache
    _, scene, context, _ = cache
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
    cam.fixedcamid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    option = mujoco.MjvOption()
    mujoco.mjv_updateScene(m, cell.data, option, None, cam, mujoco.mjtCatBit.mjCAT_ALL, scene)
    viewport = mujoco.MjrRect(0, 0, width, height)
    mujoco.mjr_render(viewport, scene, context)
    rgb = np.empty((height, width, 3), np.uint8)
    mujoco.mjr_readPixels(rgb, None, viewport, context)
    return np.ascontiguousarray(rgb[::-1])  # GL rows run bottom-up


def write_png(rgb: NDArray[np.uint8], path: str | Path) -> Path:
    """Write an RGB picture to ``path`` as PNG (through a temporary name, then renamed)."""
    from PIL import Image

    target = Path(path)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb: an (H, W, 3) uint8 array expected, got {rgb.shape} {rgb.dtype}")
    tmp = target.with_name(f".{target.name}.part")
    Image.fromarray(rgb).save(tmp, format="PNG")
    tmp.replace(target)
    return target
