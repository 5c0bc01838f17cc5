"""pyrender meshes of the scene: textured products, their code twins (instance and region codes as texels) and
the tote. Product frames: origin at the centre, millimetres; a box's front is -y and top +z, a cylinder's axis z.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from synth.atlas import Slot, pack
from synth.gl import pyrender

NEAREST = 9728  # GL_NEAREST
CODE_OBJECT, CODE_BRAND, CODE_BARCODE = 1, 2, 3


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


def _normals(positions: NDArray[np.float32], tris: NDArray[np.uint32]) -> NDArray[np.float32]:
    """Vertex normals: the area-weighted mean of the normals of the triangles a vertex belongs to."""
    a, b, c = positions[tris[:, 0]], positions[tris[:, 1]], positions[tris[:, 2]]
    face_n = np.cross(b - a, c - a)
    normals = np.zeros_like(positions)
    for k in range(3):
        np.add.at(normals, tris[:, k], face_n)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True) + 1e-12
    return normals.astype(np.float32)


Part = tuple[str, NDArray[np.float32], NDArray[np.float32], NDArray[np.uint32]]  # face, positions, uv, triangles


def _parts(p: Placed) -> list[Part]:
    """The product's surface as faces: positions (mm, object frame), face texture coordinates, triangles."""
    if p.shape == "box":
        faces = box_faces(p.size_mm["width"], p.size_mm["depth"], p.size_mm["height"])
        return [(name, *_quad(corners)) for name, corners in faces.items()]
    r, h = p.size_mm["radius"], p.size_mm["height"]
    n = 72
    angles = np.linspace(0.0, 2 * np.pi, n + 1)
    ring = np.stack([r * np.cos(angles), r * np.sin(angles)], axis=1)
    pos = np.concatenate([np.c_[ring, np.full(n + 1, h / 2)], np.c_[ring, np.full(n + 1, -h / 2)]]).astype(np.float32)
    uv = np.concatenate(
        # top ring at v = 1: pyrender uploads images bottom row first
        [np.c_[angles / (2 * np.pi), np.ones(n + 1)], np.c_[angles / (2 * np.pi), np.zeros(n + 1)]]
    ).astype(np.float32)
    tris = np.array(
        [[i, i + n + 1, i + n + 2] for i in range(n)] + [[i, i + n + 2, i + 1] for i in range(n)], dtype=np.uint32
    )
    parts: list[Part] = [("wrap", pos, uv, tris)]
    for name, z, sign in (("top", h / 2, 1.0), ("bottom", -h / 2, -1.0)):
        cap = np.c_[ring[:-1], np.full(n, z)]
        cpos = np.vstack([[0.0, 0.0, z], cap]).astype(np.float32)
        cuv = np.vstack([[0.5, 0.5], np.c_[0.5 + ring[:-1, 0] / (2 * r), 0.5 + sign * ring[:-1, 1] / (2 * r)]])
        ctris = np.array(
            [[0, 1 + i, 1 + (i + 1) % n] if sign > 0 else [0, 1 + (i + 1) % n, 1 + i] for i in range(n)],
            dtype=np.uint32,
        )
        parts.append((name, cpos, cuv.astype(np.float32), ctris))
    return parts


def code_image(face: Image.Image, regions: list[tuple[dict[str, Any] | None, int]], name: str) -> NDArray[np.uint8]:
    """A face's code texture (RGBA): object / brand / barcode in green; red full, for the material's instance
    factor to scale; the face's own resolution, so region edges land within a quarter millimetre."""
    h, w = face.height, face.width
    code = np.zeros((h, w, 4), dtype=np.uint8)
    code[..., 0] = 255
    code[..., 1] = CODE_OBJECT
    code[..., 3] = 255
    for region, value in regions:
        if region and region["face"] == name:
            rows = slice(round(region["v0"] * h), round(region["v1"] * h))
            cols = slice(round(region["u0"] * w), round(region["u1"] * w))
            code[rows, cols, 1] = value
    return code


def _rgba(image: Image.Image) -> NDArray[np.uint8]:
    # RGBA, not RGB: pyrender uploads with OpenGL's default 4-byte row alignment, so an RGB texture whose row is
    # not a multiple of 4 bytes (a 905 px cylinder wrap) comes out sheared, channels rotating from row to row.
    return np.asarray(image.convert("RGBA"), dtype=np.uint8)


class _Atlases(threading.local):
    """This thread's product atlases, as pyrender textures: a texture belongs to the thread's GL context, and the
    same products come back scene after scene."""

    def __init__(self) -> None:
        self.cache: OrderedDict[tuple[Any, ...], tuple[list[Image.Image], Any, dict[str, Slot]]] = OrderedDict()


_atlases = _Atlases()
ATLAS_CACHE_SIZE = 64


def _atlas(p: Placed, kind: str) -> tuple[Any, dict[str, Slot]]:
    """The product's look (mipmapped) or code (nearest-texel) atlas texture and the faces' slots in it."""
    names = sorted(p.faces)
    regions = [(p.brand_region, CODE_BRAND), (p.barcode_region, CODE_BARCODE)]
    key = (kind, tuple((n, id(p.faces[n])) for n in names), repr(regions) if kind == "code" else None)
    hit = _atlases.cache.get(key)
    if hit is not None and all(a is p.faces[n] for a, n in zip(hit[0], names, strict=True)):
        _atlases.cache.move_to_end(key)
        return hit[1], hit[2]
    if kind == "code":
        images = {n: code_image(p.faces[n], regions, n) for n in names}
        sampler = pyrender.Sampler(magFilter=NEAREST, minFilter=NEAREST)
    else:
        images = {n: _rgba(p.faces[n]) for n in names}
        sampler = pyrender.Sampler()
    atlas, slots = pack(images)
    texture = pyrender.Texture(source=atlas, source_channels="RGBA", sampler=sampler)
    _atlases.cache[key] = ([p.faces[n] for n in names], texture, slots)
    while len(_atlases.cache) > ATLAS_CACHE_SIZE:
        _atlases.cache.popitem(last=False)
    return texture, slots


def _mesh(parts: list[Part], slots: dict[str, Slot], material: Any) -> Any:
    """One primitive of all the parts, their texture coordinates moved into the atlas."""
    positions, uvs, normals, tris = [], [], [], []
    offset = 0
    for name, pos, uv, t in parts:
        positions.append(pos)
        uvs.append(slots[name].uv(uv))
        normals.append(_normals(pos, t))
        tris.append(t + offset)
        offset += len(pos)
    primitive = pyrender.Primitive(
        positions=np.concatenate(positions),
        normals=np.concatenate(normals),
        texcoord_0=np.concatenate(uvs),
        indices=np.concatenate(tris),
        material=material,
    )
    return pyrender.Mesh([primitive])


def product_meshes(p: Placed) -> tuple[Any, Any]:
    """The textured mesh and the code mesh of a placed product (one primitive each).

    The code mesh's texture is the product's; its material's base colour factor carries the instance in red
    (instance / 255: the FLAT shader multiplies it by the texture's full red, and 8-bit output rounds back to
    the instance exactly).
    """
    parts = _parts(p)
    look_texture, look_slots = _atlas(p, "look")
    code_texture, code_slots = _atlas(p, "code")
    look = pyrender.MetallicRoughnessMaterial(
        baseColorTexture=look_texture, baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=0.8
    )
    code = pyrender.MetallicRoughnessMaterial(
        baseColorTexture=code_texture, baseColorFactor=[p.instance / 255.0, 1.0, 1.0, 1.0], metallicFactor=0.0
    )
    return _mesh(parts, look_slots, look), _mesh(parts, code_slots, code)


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


def bounding_corners(shape: str, size_mm: dict[str, float]) -> NDArray[np.float64]:
    """The 8 corners (mm, object frame) of a product's bounding box; a cylinder's axis is its z."""
    if shape == "box":
        half = np.array([size_mm["width"], size_mm["depth"], size_mm["height"]]) / 2
    else:
        half = np.array([size_mm["radius"], size_mm["radius"], size_mm["height"] / 2])
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    corners: NDArray[np.float64] = signs * half
    return corners
