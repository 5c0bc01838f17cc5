"""Capture sessions sent to a remote server (the real one, under uvicorn) and real-cell sessions into the catalog:
answers lost on the way still end with exactly 31 view rows; a re-run takes nothing twice."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import func, select

from capture.cell import Cell
from capture.hardware import RGBD, Intrinsics
from capture.sim import SimArm
from capture.upload import RestUploader
from labeling.vocabulary import Environment
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import Label, Scene, User, View
from server.services.capture import RealCaptureRequest, SimCaptureRequest, capture_real_scene
from server.services.capture_remote import capture_real_scene_remote, capture_sim_scene_remote
from server.services.errors import InvalidInput
from server.services.product_assets import install_demo_catalog
from tests.capture.test_upload import LoseAnswers
from tests.conftest import LiveServer, Tokens


@pytest.fixture
def demo_catalog(database: Database, blobs: BlobStore, tokens: object) -> None:
    with database.write_session() as session:
        install_demo_catalog(session, blobs)


def _views(database: Database) -> list[int]:
    with database.read_session() as session:
        return sorted(session.scalars(select(View.index)))


def test_lost_answers_still_end_with_31_views_on_the_server(
    live_server: LiveServer, tokens: Tokens, database: Database, blobs: BlobStore, demo_catalog: None
) -> None:
    transport = LoseAnswers({0, 9, 20})
    request = SimCaptureRequest("remote", "tote-1", seed=3, objects=2, drop_rate=0.1, retries=1)
    with (
        RestUploader(live_server.url, tokens.admin, transport=transport, sleep=lambda s: None) as uploader,
        database.read_session() as session,
    ):
        report = capture_sim_scene_remote(session, blobs, request, uploader)
    assert transport.lost == 3
    assert report.views_taken + len(report.missing) == 31 and report.views_skipped == 0
    assert _views(database) == list(range(31))  # exactly one row per view: the lost answers stored no second one
    with database.read_session() as session:
        scene = session.scalar(select(Scene).where(Scene.name == "tote-1"))
        assert scene is not None and scene.seed == 3 and scene.environment is Environment.virtual
        assert len(scene.objects) == 2 and scene.id == report.scene_id
        assert session.scalar(select(func.count()).select_from(Label)), "no labels uploaded"
        missing = session.scalars(select(View.missing_reason).where(View.status == "missing")).all()
        assert sorted(r or "" for r in missing) == sorted(reason for _, reason in report.missing)
    with (
        RestUploader(live_server.url, tokens.admin) as uploader,
        database.read_session() as session,
    ):
        again = capture_sim_scene_remote(session, blobs, request, uploader)
    assert again.views_taken == 0 and again.views_skipped == 31 and _views(database) == list(range(31))


class StillCamera:
    intrinsics = Intrinsics(40.0, 40.0, 16.0, 12.0, 32, 24)
    depth_scale_mm = 1.0

    def capture(self) -> RGBD:
        return RGBD(np.full((24, 32, 3), 90, np.uint8), np.full((24, 32), 420, np.uint16))


def test_a_real_cell_session_into_the_catalog_and_to_a_server(
    live_server: LiveServer, tokens: Tokens, database: Database, blobs: BlobStore, admin_user: User
) -> None:
    cell = Cell()
    request = RealCaptureRequest("real", "bin-1")
    with database.write_session() as session:
        report = capture_real_scene(session, blobs, request, admin_user, SimArm(cell.home_joints), StillCamera(), cell)
    assert report.views_taken == 31 and _views(database) == list(range(31))
    with database.read_session() as session:
        scene = session.get(Scene, report.scene_id)
        assert scene is not None and scene.environment is Environment.real and scene.seed is None
    with RestUploader(live_server.url, tokens.admin) as uploader:
        remote = capture_real_scene_remote(request, uploader, SimArm(cell.home_joints), StillCamera(), cell)
    assert remote.views_skipped == 31 and remote.views_taken == 0  # the same scene: nothing twice
    with RestUploader(live_server.url, tokens.admin) as uploader:
        other = capture_real_scene_remote(
            RealCaptureRequest("real", "bin-2"), uploader, SimArm(cell.home_joints), StillCamera(), cell
        )
    assert other.views_taken == 31 and len(_views(database)) == 62
    with database.write_session() as session, pytest.raises(InvalidInput, match="retries"):
        bad = RealCaptureRequest("real", "bin-3", retries=-1)
        capture_real_scene(session, blobs, bad, admin_user, SimArm(cell.home_joints), StillCamera(), cell)
