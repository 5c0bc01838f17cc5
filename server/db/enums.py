"""The closed vocabularies of the data model, shared by models, schemas and services."""

from __future__ import annotations

import enum


class Role(enum.StrEnum):
    annotator = "annotator"
    reviewer = "reviewer"
    admin = "admin"


ROLE_RANK = {Role.annotator: 0, Role.reviewer: 1, Role.admin: 2}


class TokenKind(enum.StrEnum):
    api = "api"
    session = "session"


class DatasetKind(enum.StrEnum):
    real_train = "real_train"
    virtual_train = "virtual_train"
    benchmark = "benchmark"
    other = "other"


class Environment(enum.StrEnum):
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
    up = "up"
    down = "down"


class ProductShape(enum.StrEnum):
    box = "box"
    cylinder = "cylinder"


class ViewStatus(enum.StrEnum):
    ok = "ok"
    missing = "missing"


class ReviewStatus(enum.StrEnum):
    unreviewed = "unreviewed"
    accepted = "accepted"
    rejected = "rejected"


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


class ModelKind(enum.StrEnum):
    """What a pre-labeller model segments."""

    object = "object"
    brandname = "brandname"


class HistoryAction(enum.StrEnum):
    create = "create"
    update = "update"
    delete = "delete"


class JobStatus(enum.StrEnum):
    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"


FINISHED_JOB_STATUSES = frozenset({JobStatus.succeeded, JobStatus.failed, JobStatus.cancelled})
