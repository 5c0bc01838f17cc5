"""The factored brand-name model's training views, streamed from the blob store (:mod:`labeling.prelabel`).

A :class:`StreamedBrandViews` holds only the views' references and labels; each view is decoded when training
asks for it and dropped afterwards, so a set of tens of thousands of views trains in the memory of a few.
"""

from __future__ import annotations

from collections.abc import Sequence

from labeling.criteria import guess_reading_deg, is_visible_brandname
from labeling.masks import mask_rotated_rect, polygon_mask
from labeling.prelabel.brand_crops import BrandView, LabelledBrand, brand_view
from labeling.vocabulary import LabelKind
from server.blobs import BlobStore
from server.services.prelabel_data import ViewRef, decode_colour


def labelled_brands(ref: ViewRef, classes: Sequence[str]) -> list[LabelledBrand]:
    """The view's brand-name labels of products in ``classes`` as training reads them; a label without a reading
    direction (an old import) gets the guess from its long side."""
    index = {slug: i for i, slug in enumerate(classes)}
    out = []
    for label in ref.labels:
        if label.kind is not LabelKind.brandname or label.product not in index:
            continue
        reading = label.reading_deg
        if reading is None:
            rect = mask_rotated_rect(polygon_mask(label.polygon, ref.width, ref.height))
            if rect is None:
                continue
            reading = guess_reading_deg(rect.angle_deg)
        visible = is_visible_brandname(label.visible_fraction)
        out.append(LabelledBrand(index[label.product], label.polygon, float(reading), visible))
    return out


class StreamedBrandViews:
    """The training views of ``refs``, decoded from ``blobs`` one at a time (a ``ViewSource``)."""

    def __init__(self, blobs: BlobStore, refs: Sequence[ViewRef], classes: Sequence[str], scale: float) -> None:
        self.blobs = blobs
        self.refs = list(refs)
        self.classes = tuple(classes)
        self.scale = scale

    def __len__(self) -> int:
        return len(self.refs)

    def __getitem__(self, index: int) -> BrandView:
        ref = self.refs[index]
        colour = decode_colour(self.blobs.get(ref.colour_blob))
        return brand_view(colour, labelled_brands(ref, self.classes), self.scale, seed=ref.id)
