"""The pre-labeller's FCNs as the robot cell's perception: the composition root wires torch models into
:class:`robot.perception.Perceiver`, which the pipeline package cannot import itself (torch stays in the
pre-labeller's model modules).

Brand names come from the 4-rotation brand-name segmenter (masks, rotated rectangles, reading directions, product
names), object masks from the object net when one is given (the suction pick needs them; the two-finger pick from
brand names does not).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sqlalchemy.orm import Session

from capture.hardware import Intrinsics
from labeling.prelabel.brandnames import segment_brandnames
from labeling.prelabel.nets import Net, UNet
from labeling.prelabel.objects import ViewImages, predict_objects
from robot.perception import ObjectDetection, Perception, brand_detections, check_view
from server.blobs import BlobStore
from server.db.enums import ModelKind
from server.services.errors import InvalidInput, ServiceError
from server.services.prelabel_models import load_net


@dataclass(frozen=True)
class FcnPerceiver:
    """Perception by the trained nets: ``brand_net`` (a brand-name model), ``object_net`` (an object model, or None:
    no object masks)."""

    brand_net: Net
    object_net: UNet | None = None

    def perceive(self, colour: NDArray[np.uint8], depth_mm: NDArray[np.generic], intrinsics: Intrinsics) -> Perception:
        check_view(colour, depth_mm, intrinsics)
        brands = brand_detections(segment_brandnames(self.brand_net, colour))
        objects: tuple[ObjectDetection, ...] = ()
        if self.object_net is not None:
            depth = np.asarray(depth_mm, np.uint16)
            found = predict_objects(self.object_net, [ViewImages(colour, depth)])[0]
            objects = tuple(ObjectDetection(None, None, m.mask, m.score) for m in found)
        return Perception(brands, objects)


def fcn_perceiver(
    session: Session, blobs: BlobStore, brand_model_id: int, object_model_id: int | None = None
) -> FcnPerceiver:
    """The perceiver of the catalog's models ``brand_model_id`` (kind brandname) and ``object_model_id`` (kind
    object); a wrong id or kind is :class:`InvalidInput` whose ``field`` says which of the two
    (``brand_model_id``, ``object_model_id``), with :func:`load_net`'s reason."""

    def load(field: str, model_id: int, kind: ModelKind) -> Net:
        try:
            return load_net(session, blobs, model_id, kind)
        except InvalidInput as exc:
            raise InvalidInput(field, exc.field_message) from None
        except ServiceError as exc:  # NotFound: model N does not exist
            raise InvalidInput(field, exc.message) from None

    brand = load("brand_model_id", brand_model_id, ModelKind.brandname)
    obj = load("object_model_id", object_model_id, ModelKind.object) if object_model_id is not None else None
    if obj is not None and not isinstance(obj, UNet):
        raise InvalidInput("object_model_id", f"model {object_model_id}: expected a U-Net object model")
    return FcnPerceiver(brand, obj)
