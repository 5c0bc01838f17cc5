"""SQLAlchemy 2 typed models for every noun of the data model (DESIGN.md).

Geometry is stored in pixels (labels) and millimetres (products, poses); 4 × 4 transforms are row-major nested
lists, ``T_a_b`` mapping points in frame b to frame a.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, Boolean, Float, ForeignKey, Index, Integer, String, Text, UniqueConstraint, false, text
from sqlalchemy.orm import Mapped, mapped_column, relationship

from labeling.vocabulary import (
    BrandFacing,
    Environment,
    LabelKind,
    LabelSource,
    LabelStatus,
    ProductShape,
    Subset,
    ViewStatus,
)
from robot.trial_record import Method
from server.db.base import AUTOINCREMENT, Base, str_enum, utcnow
from server.db.enums import DatasetKind, HistoryAction, JobStatus, ModelKind, ReviewStatus, Role, TokenKind


class User(Base):
    __tablename__ = "users"
    __table_args__ = AUTOINCREMENT

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    role: Mapped[Role] = mapped_column(str_enum(Role, "role"))
    password_hash: Mapped[str] = mapped_column(String(255))
    active: Mapped[bool] = mapped_column(Boolean, default=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class AuthToken(Base):
    """An API token or a browser session; only the sha256 of the secret is stored."""

    __tablename__ = "auth_tokens"
    __table_args__ = AUTOINCREMENT

    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    kind: Mapped[TokenKind] = mapped_column(str_enum(TokenKind, "token_kind"))
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    label: Mapped[str] = mapped_column(String(128), default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[datetime | None] = mapped_column(default=None)
    # API tokens only, to the nearest TOKEN_USE_RESOLUTION (services.users): a write per use would be too many
    last_used_at: Mapped[datetime | None] = mapped_column(default=None)

    user: Mapped[User] = relationship(lazy="joined")


class Product(Base):
    """A product of the catalog. Sizes in mm; regions are rectangles in a face's texture coordinates [0, 1]."""

    __tablename__ = "products"
    __table_args__ = AUTOINCREMENT

    id: Mapped[int] = mapped_column(primary_key=True)
    slug: Mapped[str] = mapped_column(String(64), unique=True)
    brand_text: Mapped[str] = mapped_column(String(128))
    shape: Mapped[ProductShape] = mapped_column(str_enum(ProductShape, "product_shape"))
    size_mm: Mapped[dict[str, float]] = mapped_column(JSON)
    textures: Mapped[dict[str, str]] = mapped_column(JSON, default=dict)
    brand_region: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    barcode_region: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    barcode: Mapped[str | None] = mapped_column(String(32), default=None)
    T_brand_grasp: Mapped[list[list[float]] | None] = mapped_column(JSON, default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class Dataset(Base):
    __tablename__ = "datasets"
    __table_args__ = AUTOINCREMENT

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(128), unique=True)
    kind: Mapped[DatasetKind] = mapped_column(str_enum(DatasetKind, "dataset_kind"))
    description: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class Scene(Base):
    __tablename__ = "scenes"
    __table_args__ = (UniqueConstraint("dataset_id", "name"), AUTOINCREMENT)

    id: Mapped[int] = mapped_column(primary_key=True)
    dataset_id: Mapped[int] = mapped_column(ForeignKey("datasets.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(128))
    environment: Mapped[Environment] = mapped_column(str_enum(Environment, "environment"))
    subset: Mapped[Subset | None] = mapped_column(str_enum(Subset, "subset"), default=None, index=True)
    seed: Mapped[int | None] = mapped_column(Integer, default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    objects: Mapped[list[SceneObject]] = relationship(
        back_populates="scene",
        cascade="all, delete-orphan",
        order_by="SceneObject.instance",
        lazy="selectin",
    )


class SceneObject(Base):
    """One object placed in a scene; ``T_world_obj`` in mm."""

    __tablename__ = "scene_objects"
    __table_args__ = (UniqueConstraint("scene_id", "instance"), AUTOINCREMENT)

    id: Mapped[int] = mapped_column(primary_key=True)
    scene_id: Mapped[int] = mapped_column(ForeignKey("scenes.id", ondelete="CASCADE"), index=True)
    product_id: Mapped[int] = mapped_column(ForeignKey("products.id", ondelete="RESTRICT"), index=True)
    instance: Mapped[int] = mapped_column(Integer)
    T_world_obj: Mapped[list[list[float]] | None] = mapped_column(JSON, default=None)
    brand_facing: Mapped[BrandFacing | None] = mapped_column(str_enum(BrandFacing, "brand_facing"), default=None)

    scene: Mapped[Scene] = relationship(back_populates="objects")


class View(Base):
    """One camera view of a scene: image blobs, pinhole intrinsics (px) and ``T_world_cam`` (mm)."""

    __tablename__ = "views"
    __table_args__ = (UniqueConstraint("scene_id", "index"), AUTOINCREMENT)

    id: Mapped[int] = mapped_column(primary_key=True)
    scene_id: Mapped[int] = mapped_column(ForeignKey("scenes.id", ondelete="CASCADE"), index=True)
    index: Mapped[int] = mapped_column(Integer)
    status: Mapped[ViewStatus] = mapped_column(str_enum(ViewStatus, "view_status"), default=ViewStatus.ok)
    width: Mapped[int] = mapped_column(Integer)
    height: Mapped[int] = mapped_column(Integer)
    fx: Mapped[float] = mapped_column(Float)
    fy: Mapped[float] = mapped_column(Float)
    cx: Mapped[float] = mapped_column(Float)
    cy: Mapped[float] = mapped_column(Float)
    T_world_cam: Mapped[list[list[float]] | None] = mapped_column(JSON, default=None)
    colour_blob: Mapped[str | None] = mapped_column(String(64), default=None)
    colour_format: Mapped[str | None] = mapped_column(String(8), default=None)
    depth_blob: Mapped[str | None] = mapped_column(String(64), default=None)
    augmentation: Mapped[str | None] = mapped_column(String(32), default=None)
    missing_reason: Mapped[str | None] = mapped_column(String(500), default=None)  # why a capture has no images
    parent_view_id: Mapped[int | None] = mapped_column(
        ForeignKey("views.id", ondelete="CASCADE"), default=None, index=True
    )
    labels_revision: Mapped[int] = mapped_column(Integer, default=1)
    review_status: Mapped[ReviewStatus] = mapped_column(
        str_enum(ReviewStatus, "review_status"), default=ReviewStatus.unreviewed, index=True
    )
    review_comment: Mapped[str] = mapped_column(Text, default="")
    reviewed_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"), default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class Label(Base):
    """A polygon label in pixel coordinates (origin top-left) with its computed geometry."""

    __tablename__ = "labels"
    __table_args__ = (Index("ix_labels_view_kind", "view_id", "kind"), AUTOINCREMENT)

    id: Mapped[int] = mapped_column(primary_key=True)
    view_id: Mapped[int] = mapped_column(ForeignKey("views.id", ondelete="CASCADE"))
    kind: Mapped[LabelKind] = mapped_column(str_enum(LabelKind, "label_kind"))
    product_id: Mapped[int | None] = mapped_column(
        ForeignKey("products.id", ondelete="RESTRICT"), default=None, index=True
    )
    instance: Mapped[int] = mapped_column(Integer, default=0)
    polygon: Mapped[list[list[list[float]]]] = mapped_column(JSON)
    source: Mapped[LabelSource] = mapped_column(str_enum(LabelSource, "label_source"))
    status: Mapped[LabelStatus] = mapped_column(str_enum(LabelStatus, "label_status"), index=True)
    area_px: Mapped[float] = mapped_column(Float)
    bbox: Mapped[list[float]] = mapped_column(JSON)
    angle_deg: Mapped[float] = mapped_column(Float)
    near_square: Mapped[bool] = mapped_column(Boolean)
    visible_fraction: Mapped[float | None] = mapped_column(Float, default=None)
    meets_criterion: Mapped[bool] = mapped_column(Boolean)
    # brand names only: the direction the text reads, degrees in (-180, 180], counter-clockwise from +x, y up
    reading_deg: Mapped[float | None] = mapped_column(Float, default=None)
    reading_guessed: Mapped[bool] = mapped_column(Boolean, default=False, server_default=false(), index=True)
    score: Mapped[float | None] = mapped_column(Float, default=None)
    author_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"), default=None)
    revision: Mapped[int] = mapped_column(Integer, default=1)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)


class LabelRevision(Base):
    """One entry of a label's history. Kept after the label is deleted, hence no foreign key to labels."""

    __tablename__ = "label_revisions"
    __table_args__ = (Index("ix_label_revisions_label", "label_id", "revision"), AUTOINCREMENT)

    id: Mapped[int] = mapped_column(primary_key=True)
    label_id: Mapped[int] = mapped_column(Integer)
    view_id: Mapped[int] = mapped_column(Integer, index=True)
    revision: Mapped[int] = mapped_column(Integer)
    action: Mapped[HistoryAction] = mapped_column(str_enum(HistoryAction, "history_action"))
    author_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"), default=None)
    changed: Mapped[list[str]] = mapped_column(JSON, default=list)
    data: Mapped[dict[str, Any]] = mapped_column(JSON)
    at: Mapped[datetime] = mapped_column(default=utcnow)


class Job(Base):
    """Long work (export, training, pre-labelling) with its progress in [0, 1].

    Queued by the API, claimed and run by a job worker (``worker``: host:pid:name) that sends heartbeats
    (``heartbeat_at``) while it runs; ``attempts`` counts claims (a resumable job is claimed again after its worker
    died)."""

    __tablename__ = "jobs"
    __table_args__ = (Index("ix_jobs_status_id", "status", "id"), AUTOINCREMENT)

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(64))
    status: Mapped[JobStatus] = mapped_column(str_enum(JobStatus, "job_status"), default=JobStatus.queued)
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    message: Mapped[str] = mapped_column(Text, default="")
    params: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"), default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(default=None)
    worker: Mapped[str | None] = mapped_column(String(200), default=None)
    heartbeat_at: Mapped[datetime | None] = mapped_column(default=None)
    started_at: Mapped[datetime | None] = mapped_column(default=None)
    attempts: Mapped[int] = mapped_column(Integer, default=0, server_default="0")


class PrelabelModel(Base):
    """A trained (or imported) pre-labeller checkpoint with what trained it and how well it did.

    ``config`` is the net's architecture and input contract (``labeling.prelabel.nets.NetConfig``);
    ``trained_on`` lists the label ids of the training targets, ``metrics`` the held-out IoU and timings.
    """

    __tablename__ = "prelabel_models"
    __table_args__ = AUTOINCREMENT

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(128))
    kind: Mapped[ModelKind] = mapped_column(str_enum(ModelKind, "model_kind"))
    dataset_id: Mapped[int | None] = mapped_column(
        ForeignKey("datasets.id", ondelete="SET NULL"), default=None, index=True
    )
    checkpoint_blob: Mapped[str] = mapped_column(String(64))
    config: Mapped[dict[str, Any]] = mapped_column(JSON)
    trained_on: Mapped[list[int]] = mapped_column(JSON, default=list)
    metrics: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id", ondelete="SET NULL"), default=None)
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"), default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class LoginFailure(Base):
    """A failed login, by user name and by client address; recent ones throttle further tries (in the database,
    so every API worker sees the same count)."""

    __tablename__ = "login_failures"
    __table_args__ = AUTOINCREMENT

    id: Mapped[int] = mapped_column(primary_key=True)
    key: Mapped[str] = mapped_column(String(200), index=True)  # "user:<name>" or "addr:<ip>"
    at: Mapped[datetime] = mapped_column(default=utcnow, index=True)


class TrialRun(Base):
    """One run of the placement trials (issue 19): ``method`` on every object of benchmark dataset ``dataset_id``
    with ``perception`` "truth" or "fcn" (then ``model_id``, the brand-name model), seeded by ``seed``, in the cell
    described by ``cell`` (its name and parameters). A re-run with the same parameters continues this row.

    NULL ``model_id`` never collides in a unique constraint (PostgreSQL and SQLite alike), hence the second, partial
    unique index for runs without a model; the service finds the run by these columns either way.
    """

    __tablename__ = "trial_runs"
    __table_args__ = (
        UniqueConstraint("dataset_id", "method", "perception", "model_id", "seed"),
        Index(
            "uq_trial_runs_without_model",
            "dataset_id",
            "method",
            "perception",
            "seed",
            unique=True,
            sqlite_where=text("model_id IS NULL"),
            postgresql_where=text("model_id IS NULL"),
        ),
        AUTOINCREMENT,
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    # no index of its own: the unique constraint's index begins with it (so do the trials' run_id below)
    dataset_id: Mapped[int] = mapped_column(ForeignKey("datasets.id", ondelete="CASCADE"))
    method: Mapped[Method] = mapped_column(str_enum(Method, "trial_method"))
    perception: Mapped[str] = mapped_column(String(16))
    # RESTRICT: a model that trials used is part of their evidence
    model_id: Mapped[int | None] = mapped_column(
        ForeignKey("prelabel_models.id", ondelete="RESTRICT"), default=None, index=True
    )
    seed: Mapped[int] = mapped_column(Integer)
    cell: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(default=None)
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"), default=None)


class OperatorQuestion(Base):
    """A question a real cell's trial run asks its operator in the browser (issue 19): ``kind`` "lay_out" (is scene
    ``scene`` laid out?), "place" (is object ``instance`` in its bin, brand out?) or "in_tote" (does the failed
    item still lie in the tote?), in words in ``text``. ``answer`` stays NULL until someone answers (yes / no), then
    ``answered_at`` and ``answered_by_id`` say when and who; an answered question is never answered again."""

    __tablename__ = "operator_questions"
    __table_args__ = (AUTOINCREMENT,)

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("trial_runs.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(16))
    scene: Mapped[str] = mapped_column(String(128))
    instance: Mapped[int | None] = mapped_column(Integer, default=None)
    text: Mapped[str] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    answer: Mapped[bool | None] = mapped_column(Boolean, default=None)
    answered_at: Mapped[datetime | None] = mapped_column(default=None)
    answered_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"), default=None)


class Trial(Base):
    """One trial of a run: object ``instance`` of benchmark scene ``scene_id`` aimed at shelf bin ``bin``.

    ``outcomes`` maps each stage the method scores to true / false / null (not reached or not attempted);
    ``transitions`` is the state machine's log (``t_s`` in s since the trial began, source, target, reason);
    ``traces`` sensor rows by name (first column the time in s); ``seconds`` wall-clock seconds per state;
    ``final_T_world_obj`` where the object ended (4 × 4, mm, the cell's world frame), ``final_place`` where it was
    judged to be; ``keyframes`` blob digests of PNG key frames by moment. ``retry`` marks the retry of a failed item
    at the end of its scene, kept apart from first attempts.
    """

    __tablename__ = "trials"
    __table_args__ = (UniqueConstraint("run_id", "scene_id", "instance", "retry"), AUTOINCREMENT)

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("trial_runs.id", ondelete="CASCADE"))
    scene_id: Mapped[int] = mapped_column(ForeignKey("scenes.id", ondelete="CASCADE"), index=True)
    instance: Mapped[int] = mapped_column(Integer)
    product_id: Mapped[int] = mapped_column(ForeignKey("products.id", ondelete="RESTRICT"), index=True)
    subset: Mapped[Subset] = mapped_column(str_enum(Subset, "subset"))
    brand_facing: Mapped[BrandFacing] = mapped_column(str_enum(BrandFacing, "brand_facing"))
    bin: Mapped[str] = mapped_column(String(32))
    retry: Mapped[bool] = mapped_column(Boolean, default=False)
    attempted: Mapped[bool] = mapped_column(Boolean)
    outcomes: Mapped[dict[str, bool | None]] = mapped_column(JSON)
    succeeded: Mapped[bool] = mapped_column(Boolean)
    transitions: Mapped[list[dict[str, Any]]] = mapped_column(JSON, default=list)
    traces: Mapped[dict[str, list[list[float]]]] = mapped_column(JSON, default=dict)
    seconds: Mapped[dict[str, float]] = mapped_column(JSON, default=dict)
    sim_seconds: Mapped[float] = mapped_column(Float, default=0.0)
    final_T_world_obj: Mapped[list[list[float]] | None] = mapped_column(JSON, default=None)
    final_place: Mapped[str | None] = mapped_column(String(32), default=None)
    failure: Mapped[str | None] = mapped_column(Text, default=None)
    keyframes: Mapped[dict[str, str]] = mapped_column(JSON, default=dict)
    seed: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
