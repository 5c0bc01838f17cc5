"""Simulated capture sessions written into the catalog: faults, protective stops, resume, draft labels."""

from __future__ import annotations

import pytest
from sqlalchemy import func, select

from labeling.vocabulary import LabelSource, LabelStatus, ViewStatus
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import Dataset, Label, Scene, User, View
from server.services.capture import SimCaptureRequest, capture_sim_scene, missing_reasons
from server.services.errors import InvalidInput
from server.services.product_assets import install_demo_catalog


@pytest.fixture
def demo_catalog(database: Database, blobs: BlobStore, tokens: object) -> None:
    with database.write_session() as session:
        install_demo_catalog(session, blobs)


def test_dropped_frames_and_a_protective_stop_end_with_31_views_or_missing_rows(
    database: Database, blobs: BlobStore, admin_user: User, demo_catalog: None
) -> None:
    asked: list[str] = []

    def confirm(reason: str) -> bool:
        asked.append(reason)
        return True

    request = SimCaptureRequest(
        "cap", "s1", seed=4, objects=3, drop_rate=0.1, retries=0, protective_stop_on_moves=frozenset({7})
    )
    with database.write_session() as session:
        report = capture_sim_scene(session, blobs, request, admin_user, confirm=confirm)
    assert len(asked) == 1 and report.stopped is None
    # retries=0 at 10 % drops: some views of 31 are lost with high probability for this seed; all are accounted for
    assert report.missing and report.views_taken + len(report.missing) == 31
    assert all("frame dropped" in reason for _, reason in report.missing)
    with database.read_session() as session:
        views = session.scalars(select(View).where(View.scene_id == report.scene_id).order_by(View.index)).all()
        assert [v.index for v in views] == list(range(31))
        for v in views:
            if v.status is ViewStatus.ok:
                assert v.colour_blob and v.depth_blob and v.T_world_cam is not None
            else:
                assert v.colour_blob is None and v.depth_blob is None
        reasons = missing_reasons(session, report.scene_id)
        assert reasons == dict(report.missing)
        # the labels: synth's, stored as drafts on the views that were taken
        labels = session.scalars(select(Label).join(View).where(View.scene_id == report.scene_id)).all()
        assert labels and {(lb.status, lb.source) for lb in labels} == {(LabelStatus.draft, LabelSource.synthetic)}
        assert {lb.view_id for lb in labels} <= {v.id for v in views if v.status is ViewStatus.ok}
        scene = session.get(Scene, report.scene_id)
        assert scene is not None and scene.seed == 4 and len(scene.objects) == 3
        assert all(o.T_world_obj is not None and o.brand_facing is not None for o in scene.objects)


def test_a_refused_protective_stop_leaves_the_rest_to_a_rerun_without_duplicates(
    database: Database, blobs: BlobStore, admin_user: User, demo_catalog: None
) -> None:
    request = SimCaptureRequest("cap", "s2", seed=1, objects=2, protective_stop_on_moves=frozenset({10}))
    with database.write_session() as session:
        first = capture_sim_scene(session, blobs, request, admin_user, confirm=lambda reason: False)
    assert first.stopped is not None and first.views_taken == 10 and not first.missing
    with database.write_session() as session:
        # the same stop schedule again would stop at move 10 of this run: the rerun has no stop
        again = SimCaptureRequest("cap", "s2", seed=99, objects=2)
        second = capture_sim_scene(session, blobs, again, admin_user)
    assert second.stopped is None and second.views_skipped == 10 and second.views_taken == 21
    assert second.scene_id == first.scene_id
    with database.read_session() as session:
        indices = session.scalars(select(View.index).where(View.scene_id == first.scene_id)).all()
        assert sorted(indices) == list(range(31))
        scene = session.get(Scene, first.scene_id)
        assert scene is not None and scene.seed == 1  # resumed with the scene's own seed, not the new one
    with database.write_session() as session:
        third = capture_sim_scene(session, blobs, again, admin_user)
    assert third.views_taken == 0 and third.views_skipped == 31


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"drop_rate": 1.0}, "drop_rate"),
        ({"retries": -1}, "retries"),
        ({"objects": 0}, "objects"),
        ({"scene": "bad/name"}, "scene"),
        ({"seed": -1}, "seed"),
        ({"seed": 2**31}, "seed"),
        ({"protective_stop_on_moves": frozenset({-1})}, "protective_stop_on_moves"),
    ],
)
def test_bad_requests_name_the_field_and_store_nothing(
    database: Database,
    blobs: BlobStore,
    admin_user: User,
    change: dict[str, object],
    field: str,
) -> None:
    base = {"dataset": "cap", "scene": "s1"}
    request = SimCaptureRequest(**{**base, **change})  # type: ignore[arg-type]
    with database.write_session() as session, pytest.raises(InvalidInput) as err:
        capture_sim_scene(session, blobs, request, admin_user)
    assert err.value.field == field
    with database.read_session() as session:
        assert session.scalar(select(func.count()).select_from(Dataset)) == 0


def test_a_failure_before_the_scene_is_stored_leaves_no_empty_dataset(
    database: Database,
    blobs: BlobStore,
    admin_user: User,
    demo_catalog: None,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import server.services.capture as service

    def broken(*args: object, **kwargs: object) -> object:
        raise RuntimeError("synth failed")

    monkeypatch.setattr(service, "synth_scene", broken)
    with database.write_session() as session, pytest.raises(RuntimeError, match="synth failed"):
        capture_sim_scene(session, blobs, SimCaptureRequest("cap", "s1"), admin_user)
    with database.read_session() as session:
        assert session.scalar(select(func.count()).select_from(Dataset)) == 0
