"""A picture of a rendered view beside its automatic labels: objects filled by instance, brand names green
(red when they fail the ±45° / 50 % criterion), barcodes blue, and the depth map."""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from synth.annotate import AutoLabel
from synth.render import Frame

PALETTE = [
    (230, 90, 60),
    (60, 140, 230),
    (240, 190, 40),
    (150, 90, 220),
    (60, 200, 160),
    (220, 80, 160),
    (130, 200, 60),
]


def compose(frame: Frame, labels: list[AutoLabel]) -> Image.Image:
    colour = Image.fromarray(frame.colour)
    overlay = colour.copy()
    draw = ImageDraw.Draw(overlay, "RGBA")
    for label in labels:
        for part in label.parts:
            points = [tuple(p) for p in part]
            if label.kind == "object":
                r, g, b = PALETTE[(label.instance - 1) % len(PALETTE)]
                draw.polygon(points, fill=(r, g, b, 90), outline=(r, g, b, 255))
            elif label.kind == "brandname":
                draw.polygon(
                    points, outline=(40, 230, 70, 255) if label.meets_criterion else (255, 40, 40, 255), width=3
                )
            else:
                draw.polygon(points, outline=(40, 120, 255, 255), width=2)
    depth = frame.depth_mm.astype(np.float32)
    valid = depth > 0
    lo, hi = np.percentile(depth[valid], [1, 99]) if valid.any() else (0.0, 1.0)
    grey = (255 * (1 - np.clip((depth - lo) / max(hi - lo, 1.0), 0, 1)) * valid).astype(np.uint8)
    canvas = Image.new("RGB", (colour.width * 3, colour.height), "white")
    canvas.paste(colour, (0, 0))
    canvas.paste(overlay, (colour.width, 0))
    canvas.paste(Image.fromarray(grey).convert("RGB"), (2 * colour.width, 0))
    return canvas
