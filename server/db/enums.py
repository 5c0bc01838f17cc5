"""The server's own closed vocabularies (users, reviews, history, jobs); the domain's are in ``labeling.vocabulary``."""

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


class ReviewStatus(enum.StrEnum):
    unreviewed = "unreviewed"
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
