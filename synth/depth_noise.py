"""An SR300-like depth model: what a RealSense SR300 would give where the renderer gives exact depth (pure numpy).

Units: depth in millimetres along the optical axis, ``uint16``, 0 = no depth (as the renderer and the SR300 write
it); colour is the view's RGB ``uint8`` image, used only to find the surfaces the camera cannot see in infrared.
The SR300 is a coded-light camera: its depth comes from the disparity of a projected infrared pattern, so

- **axial noise** grows with depth squared (a fixed disparity error δ gives δz = z² δ / (f b)): Gaussian with
  σ(z) = ``sigma_mm`` + ``sigma_per_mm2`` · z², part of it per pixel and part spatially correlated (the pattern is
  decoded over a neighbourhood, so neighbouring errors agree); then quantised to whole millimetres;
- **holes at depth edges**: where the depth jumps by more than ``edge_jump_mm`` the pattern is shadowed or its code
  broken, so a band of ``edge_px`` pixels around the jump loses depth with probability ``edge_drop``;
- **holes on dark surfaces**: a surface whose luminance is below ``dark_level`` reflects too little of the pattern;
  the drop probability rises linearly to ``dark_drop`` at black;
- **holes on shiny surfaces**: specular highlights saturate the sensor; the rendered colour has no material
  channel, so near-saturated pixels (luminance above ``shiny_level``) stand in for them, dropped with ``shiny_drop``;
- **speckle**: scattered small holes, probability ``speckle_drop`` per hole-block;
- **range**: depth outside [``min_mm``, ``max_mm``] (the SR300's 0.2–1.5 m) is 0.

Holes fall in blocks of ``hole_block_px`` pixels (the decoder fails on a neighbourhood, not a lone pixel). All
randomness comes from the passed ``numpy.random.Generator``: the same generator state gives the same depth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

LUMA = np.array([0.299, 0.587, 0.114], np.float32)  # Rec. 601 luminance of RGB


@dataclass(frozen=True)
class SR300Noise:
    """Parameters of the model (depth in mm, luminance in 0–255, probabilities in [0, 1])."""

    sigma_mm: float = 0.3  # σ at z = 0
    sigma_per_mm2: float = 2.5e-6  # σ grows by this times z² (mm⁻¹): 1.4 mm at 650 mm, 2.8 at 1 m, 5.9 at 1.5 m
    correlated: float = 0.5  # fraction of the variance that is spatially correlated
    correlation_px: int = 8  # its length scale
    edge_jump_mm: float = 15.0
    edge_px: int = 2
    edge_drop: float = 0.6
    dark_level: float = 45.0
    dark_drop: float = 0.9
    shiny_level: float = 245.0
    shiny_drop: float = 0.8
    speckle_drop: float = 0.005
    hole_block_px: int = 2
    min_mm: float = 200.0
    max_mm: float = 1500.0

    def sigma_at(self, depth_mm: NDArray[np.floating] | float) -> NDArray[np.float64]:
        """Standard deviation (mm) of the axial noise at ``depth_mm``."""
        z = np.asarray(depth_mm, np.float64)
        return np.asarray(self.sigma_mm + self.sigma_per_mm2 * z * z, np.float64)


def _box_blur(field: NDArray[np.float64], radius: int) -> NDArray[np.float64]:
    """Mean over a (2r+1)² window (edges replicated), by cumulative sums along each axis."""
    if radius < 1:
        return field
    out = field
    for axis in (0, 1):
        pad = [(0, 0), (0, 0)]
        pad[axis] = (radius + 1, radius)
        c = np.cumsum(np.pad(out, pad, mode="edge"), axis=axis)
        n = out.shape[axis]
        hi = np.take(c, np.arange(2 * radius + 1, 2 * radius + 1 + n), axis=axis)
        lo = np.take(c, np.arange(0, n), axis=axis)
        out = (hi - lo) / (2 * radius + 1)
    return out


def _correlated_unit(shape: tuple[int, int], scale_px: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """A spatially correlated field of zero mean and unit standard deviation."""
    height, width = shape
    if scale_px < 2:
        return rng.standard_normal(shape)
    coarse = rng.standard_normal((-(-height // scale_px) + 1, -(-width // scale_px) + 1))
    blocky = np.repeat(np.repeat(coarse, scale_px, axis=0), scale_px, axis=1)[:height, :width]
    smooth = _box_blur(blocky, scale_px // 2)
    std = float(smooth.std())
    return smooth / std if std > 0 else smooth


def _blocks(probability: NDArray[np.float64], block: int, rng: np.random.Generator) -> NDArray[np.bool_]:
    """Drop decisions made per ``block`` × ``block`` cell at the cell's mean probability."""
    height, width = probability.shape
    if block <= 1:
        return rng.random(probability.shape) < probability
    bh, bw = -(-height // block), -(-width // block)
    padded = np.zeros((bh * block, bw * block))
    padded[:height, :width] = probability
    cell = padded.reshape(bh, block, bw, block).max(axis=(1, 3))
    drop = rng.random(cell.shape) < cell
    return np.repeat(np.repeat(drop, block, axis=0), block, axis=1)[:height, :width]


def depth_edges(depth_mm: NDArray[np.uint16], jump_mm: float, band_px: int) -> NDArray[np.bool_]:
    """Pixels within ``band_px`` of a jump of more than ``jump_mm`` between 4-neighbours (or to a pixel without
    depth)."""
    z = depth_mm.astype(np.float64)
    edge = np.zeros(z.shape, bool)
    for axis in (0, 1):
        diff = np.abs(np.diff(z, axis=axis))
        zero = np.diff((z == 0).astype(np.int8), axis=axis) != 0
        jump = (diff > jump_mm) | zero
        if axis == 0:
            edge[:-1] |= jump
            edge[1:] |= jump
        else:
            edge[:, :-1] |= jump
            edge[:, 1:] |= jump
    grown = edge.copy()
    for _ in range(max(band_px - 1, 0)):  # a 4-connected dilation per step
        step = grown.copy()
        step[1:] |= grown[:-1]
        step[:-1] |= grown[1:]
        step[:, 1:] |= grown[:, :-1]
        step[:, :-1] |= grown[:, 1:]
        grown = step
    return grown


def sr300_depth(
    depth_mm: NDArray[np.uint16],
    colour: NDArray[np.uint8] | None,
    rng: np.random.Generator,
    noise: SR300Noise | None = None,
) -> NDArray[np.uint16]:
    """``depth_mm`` (``uint16`` mm, 0 = none) as an SR300 would measure it; ``colour`` (RGB ``uint8`` of the same
    size, or None: no dark or shiny holes) locates the surfaces it cannot see. Returns new ``uint16`` mm."""
    p = noise or SR300Noise()
    if depth_mm.ndim != 2:
        raise ValueError(f"depth_mm must be (H, W), got shape {depth_mm.shape}")
    if colour is not None and colour.shape[:2] != depth_mm.shape:
        raise ValueError(f"colour is {colour.shape[:2]}, depth_mm {depth_mm.shape}: they must be the same size")
    z = depth_mm.astype(np.float64)
    valid = z > 0
    sigma = p.sigma_at(z)
    white = rng.standard_normal(z.shape)
    correlated = _correlated_unit(z.shape, p.correlation_px, rng)
    unit = np.sqrt(1.0 - p.correlated) * white + np.sqrt(p.correlated) * correlated
    noisy = np.rint(z + sigma * unit)
    drop_p = np.full(z.shape, p.speckle_drop)
    drop_p[depth_edges(depth_mm, p.edge_jump_mm, p.edge_px)] = p.edge_drop
    if colour is not None:
        luma = colour[..., :3].astype(np.float32) @ LUMA
        dark = np.clip((p.dark_level - luma) / p.dark_level, 0.0, 1.0) * p.dark_drop
        drop_p = np.maximum(drop_p, dark)
        drop_p[luma > p.shiny_level] = np.maximum(drop_p[luma > p.shiny_level], p.shiny_drop)
    holes = _blocks(drop_p, p.hole_block_px, rng)
    keep = valid & ~holes & (noisy >= p.min_mm) & (noisy <= p.max_mm)
    return np.where(keep, noisy, 0).astype(np.uint16)
