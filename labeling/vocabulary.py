"""The closed vocabularies of the domain, shared by the pipelines (synth, capture, robot) and the server.

The server's database stores these values as they are; the server-only ones (roles, job states, review states,
history actions) live in ``server.db.enums``.
"""

from __future__ import annotations

import enum


class Environment(enum.StrEnum):
    """Where a scene was captured: a real cell or a rendered (virtual) one."""

    real = "real"
    virtual = "virtual"


class Subset(enum.StrEnum):
    """Benchmark test subsets of the brand-name paper (Table II/III)."""

    single_1 = "single-1"
    duplicated_2 = "duplicated-2"
    multiple_2 = "multiple-2"
    clutter_3 = "clutter-3"
    clutter_5 = "clutter-5"
    clutter_7 = "clutter-7"


class BrandFacing(enum.StrEnum):
    """Whether an object's brand-name face points up (to the camera over the tote) or down."""

    up = "up"
    down = "down"


class ProductShape(enum.StrEnum):
    box = "box"
    cylinder = "cylinder"


class ViewStatus(enum.StrEnum):
    """A view was taken (ok) or could not be (missing: the hardware failed; the paper's 22 of 28,520)."""

    ok = "ok"
    missing = "missing"


class LabelKind(enum.StrEnum):
    object = "object"
    brandname = "brandname"
    barcode = "barcode"


class LabelSource(enum.StrEnum):
    manual = "manual"
    prelabel = "prelabel"
    synthetic = "synthetic"
    imported = "imported"


class LabelStatus(enum.StrEnum):
    draft = "draft"
    accepted = "accepted"
    rejected = "rejected"
