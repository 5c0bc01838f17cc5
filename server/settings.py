"""The one settings object of the service; every value can be set by a ``TEXTPNP_`` environment variable."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Service configuration. Paths are relative to the working directory unless absolute."""

    model_config = SettingsConfigDict(env_prefix="TEXTPNP_", extra="ignore")

    data_dir: Path = Field(default=Path("data"), description="Folder for the SQLite file and blobs.")
    database_url: str | None = Field(
        default=None,
        description="SQLAlchemy URL; defaults to a SQLite file <data_dir>/textpnp.db.",
    )
    blob_dir: Path | None = Field(default=None, description="Blob store root; defaults to <data_dir>/blobs.")
    public_read: bool = Field(default=False, description="Allow reads without authentication.")
    max_upload_mb: float = Field(default=64.0, gt=0, description="Largest accepted request body, MiB.")
    session_days: float = Field(default=14.0, gt=0, description="Lifetime of a browser login session, days.")
    thumbnail_px: int = Field(default=256, ge=32, le=1024, description="Longest side of a thumbnail, px.")
    max_polygon_vertices: int = Field(
        default=10_000, ge=3, description="Most vertices of one label, all its parts together (422 beyond)."
    )
    max_label_parts: int = Field(default=100, ge=1, description="Most parts (polygons) of one label (422 beyond).")
    max_request_vertices: int = Field(
        default=200_000, ge=3, description="Most vertices of one save of a view's labels, all labels together (422)."
    )
    max_image_pixels: int = Field(
        default=40_000_000, ge=1, description="Most pixels (width × height) of an uploaded or imported image."
    )
    max_archive_mb: float = Field(
        default=8192.0, gt=0, description="Most bytes, MiB, that an imported zip may inflate to (all members)."
    )
    max_archive_ratio: float = Field(
        default=100.0, gt=1, description="Largest inflated / compressed size of a zip member of 1 MiB or more."
    )
    max_archive_members: int = Field(default=200_000, ge=1, description="Most files in an imported zip.")
    forwarded_allow_ips: str | None = Field(
        default=None,
        description="Comma-separated addresses of reverse proxies whose X-Forwarded-For is believed (none by default).",
    )
    secure_cookies: bool = Field(default=False, description="Mark the session cookie Secure (behind HTTPS).")
    login_failures_per_user: int = Field(default=10, ge=1, description="Failed logins for one name per window.")
    login_failures_per_address: int = Field(default=50, ge=1, description="Failed logins from one address per window.")
    login_window_minutes: float = Field(default=15.0, gt=0, description="The window of those limits, minutes (429).")
    host: str = "127.0.0.1"
    port: int = 8000
    jobs_in_process: bool | None = Field(
        default=None,
        description="Run queued jobs inside the API process too (None: yes on SQLite, no on PostgreSQL, where "
        "`textpnp worker` processes run them).",
    )
    api_threads: int = Field(
        default=40, ge=1, le=1000, description="Requests one API process works on at once (its worker threads)."
    )
    job_concurrency: int = Field(
        default=1, ge=0, le=64, description="Jobs one worker process (or the API, when it runs jobs) runs at once."
    )
    job_heartbeat_s: float = Field(
        default=2.0, gt=0, description="How often a job worker reports a running job alive, s."
    )
    job_stale_s: float = Field(
        default=20.0,
        gt=0,
        description="A running job whose worker sent no heartbeat for this long is failed or resumed, s.",
    )
    job_poll_s: float = Field(default=1.0, gt=0, description="How often an idle job worker looks for queued jobs, s.")
    max_open_jobs: int = Field(
        default=20, ge=1, description="Queued or running jobs one user may have at once (429 beyond)."
    )
    job_max_attempts: int = Field(default=3, ge=1, description="Claims of one job before its worker deaths fail it.")

    @model_validator(mode="after")
    def _heartbeats_fit(self) -> Settings:
        if self.job_stale_s < 2 * self.job_heartbeat_s:
            raise ValueError(
                f"job_stale_s ({self.job_stale_s}) must be at least twice job_heartbeat_s ({self.job_heartbeat_s}): "
                "a live worker would be taken for dead"
            )
        return self

    @property
    def runs_jobs_in_process(self) -> bool:
        """Whether the API process runs queued jobs itself (the one-command demo on SQLite does)."""
        if self.jobs_in_process is not None:
            return self.jobs_in_process
        return self.resolved_database_url.startswith("sqlite")

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'textpnp.db').as_posix()}"

    @property
    def resolved_blob_dir(self) -> Path:
        return self.blob_dir if self.blob_dir is not None else self.data_dir / "blobs"

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings, read once from the environment."""
    return Settings()
