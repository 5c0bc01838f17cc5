"""Decoding and checking uploaded images; thumbnails."""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass

from PIL import Image, UnidentifiedImageError

from server.settings import get_settings

COLOUR_FORMATS = {"PNG": "png", "JPEG": "jpeg"}
MEDIA_TYPES = {"png": "image/png", "jpeg": "image/jpeg"}
DEPTH_MODES = {"I;16", "I;16B", "I;16L"}
# Pillow's own decompression-bomb guard, for images opened without ``_open`` (stored blobs): it raises past twice
# this. Uploads are held to ``Settings.max_image_pixels`` before any pixel is decoded.
PILLOW_MAX_IMAGE_PIXELS = 100_000_000


class ImageError(ValueError):
    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


@dataclass(frozen=True)
class DecodedImage:
    width: int
    height: int
    format: str
    mode: str


def _open(data: bytes, field: str) -> Image.Image:
    """Open and fully decode an upload, refusing one of more than ``Settings.max_image_pixels`` pixels from its
    header, before a decoded pixel takes memory (a 100 Mpx RGBA PNG decodes to 400 MB)."""
    if not data:
        raise ImageError(field, "is empty")
    limit = get_settings().max_image_pixels
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            image = Image.open(io.BytesIO(data))
            if image.width * image.height > limit:
                raise ImageError(
                    field,
                    f"is {image.width} × {image.height} px, more than the limit of {limit:,} pixels "
                    "(TEXTPNP_MAX_IMAGE_PIXELS)",
                )
            image.load()
    except (UnidentifiedImageError, OSError, SyntaxError, Image.DecompressionBombWarning) as exc:
        raise ImageError(field, f"is not a decodable image ({exc.__class__.__name__}: {exc})") from None
    except Image.DecompressionBombError:
        raise ImageError(field, f"has more than {limit:,} pixels (TEXTPNP_MAX_IMAGE_PIXELS)") from None
    except ImageError:
        raise
    except ValueError as exc:
        raise ImageError(field, f"is not a decodable image ({exc.__class__.__name__}: {exc})") from None
    return image


def decode_colour(data: bytes, field: str = "colour") -> DecodedImage:
    """Check a colour upload: a decodable PNG or JPEG."""
    image = _open(data, field)
    if image.format not in COLOUR_FORMATS:
        raise ImageError(field, f"must be PNG or JPEG, got {image.format}")
    return DecodedImage(image.width, image.height, COLOUR_FORMATS[image.format], image.mode)


def decode_depth(data: bytes, width: int, height: int, field: str = "depth") -> DecodedImage:
    """Check a depth upload: a single-channel 16-bit PNG (millimetres) of the colour image's size."""
    image = _open(data, field)
    if image.format != "PNG":
        raise ImageError(field, f"must be a 16-bit PNG, got {image.format}")
    if image.mode not in DEPTH_MODES:
        raise ImageError(field, f"must be a single-channel 16-bit PNG (depth in mm), got mode {image.mode}")
    if (image.width, image.height) != (width, height):
        raise ImageError(
            field, f"size {image.width} × {image.height} differs from the colour image's {width} × {height}"
        )
    return DecodedImage(image.width, image.height, "png", image.mode)


def make_thumbnail(data: bytes, max_side_px: int) -> bytes:
    """A JPEG whose longest side is at most ``max_side_px``."""
    source = Image.open(io.BytesIO(data))
    source.draft("RGB", (max_side_px, max_side_px))
    image = source.convert("RGB")
    image.thumbnail((max_side_px, max_side_px), Image.Resampling.BILINEAR)
    out = io.BytesIO()
    image.save(out, format="JPEG", quality=85)
    return out.getvalue()


def depth_preview(data: bytes) -> bytes:
    """An 8-bit PNG of a 16-bit depth image for display: near is bright, far dark, no depth (0) transparent."""
    import numpy as np

    depth = np.asarray(Image.open(io.BytesIO(data)), dtype=np.float32)
    valid = depth > 0
    rgba = np.zeros((*depth.shape, 4), dtype=np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [1, 99])
        scaled = 1.0 - np.clip((depth - lo) / max(hi - lo, 1.0), 0.0, 1.0)
        rgba[..., 0] = (255 * scaled).astype(np.uint8)
        rgba[..., 1] = (255 * (1 - np.abs(scaled - 0.5) * 2)).astype(np.uint8)
        rgba[..., 2] = (255 * (1 - scaled)).astype(np.uint8)
        rgba[..., 3] = np.where(valid, 255, 0).astype(np.uint8)
    out = io.BytesIO()
    Image.fromarray(rgba).save(out, format="PNG")
    return out.getvalue()


Image.MAX_IMAGE_PIXELS = PILLOW_MAX_IMAGE_PIXELS
