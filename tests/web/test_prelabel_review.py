"""The pre-labelling loop in a real Chromium: run the pre-labeller from the dataset page, watch its job, accept
its draft in the editor; and click-to-segment in the editor."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from playwright.sync_api import expect
from sqlalchemy import select

from labeling.masks import iou, polygon_mask
from labeling.vocabulary import LabelKind, LabelSource, LabelStatus
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import Label, View
from server.services.prelabel_models import import_model
from tests.web.conftest import Login, click_at, open_editor, wait_saved

pytestmark = [pytest.mark.browser, pytest.mark.sqlite_only]


def _unlabel(database: Database, view_id: int) -> np.ndarray:
    """Delete a view's object labels, returning their mask (the ground truth to compare with)."""
    with database.write_session() as session:
        view = session.get(View, view_id)
        assert view is not None
        truth = np.zeros((view.height, view.width), bool)
        for label in session.scalars(select(Label).where(Label.view_id == view_id, Label.kind == LabelKind.object)):
            truth |= polygon_mask(label.polygon, view.width, view.height)
            session.delete(label)
        session.commit()
    return truth


def _largest_view(database: Database) -> int:
    with database.read_session() as session:
        label = session.scalars(
            select(Label).where(Label.kind == LabelKind.object).order_by(Label.area_px.desc())
        ).first()
        assert label is not None
        return label.view_id


def test_prelabel_draft_accepted_in_the_editor_becomes_an_accepted_label(
    login: Login,
    database: Database,
    blobs: BlobStore,
    single_dataset: int,
    object_checkpoint: bytes,
    screenshots: Path,
) -> None:
    view_id = _largest_view(database)
    _unlabel(database, view_id)
    with database.write_session() as session:
        model = import_model(session, blobs, object_checkpoint, "session model", None, single_dataset)
    page = login("rita")
    page.goto(f"/datasets/{single_dataset}")
    page.select_option("#prelabel-model", str(model.id))
    page.click("#prelabel-run")
    expect(page.locator("#prelabel-jobs li.succeeded .message")).to_contain_text("1 drafts on 1 views", timeout=60_000)
    page.screenshot(path=str(screenshots / "prelabel-job.png"))
    with database.read_session() as session:
        draft = session.scalars(select(Label).where(Label.view_id == view_id, Label.kind == LabelKind.object)).one()
        assert (draft.source, draft.status) == (LabelSource.prelabel, LabelStatus.draft)
    open_editor(page, view_id)
    expect(page.locator("path.draft.kind-object")).to_have_count(1)
    page.click("#accept-all")
    wait_saved(page)
    expect(page.locator("path.draft.kind-object")).to_have_count(0)
    with database.read_session() as session:
        accepted = session.get(Label, draft.id)
        assert accepted is not None and accepted.status is LabelStatus.accepted and accepted.revision == 2


def test_click_to_segment_in_the_editor_adds_a_draft_outline(
    login: Login, database: Database, single_dataset: int, screenshots: Path
) -> None:
    view_id = _largest_view(database)
    truth = _unlabel(database, view_id)
    dist = cv2.distanceTransform(truth.astype(np.uint8), cv2.DIST_L2, 5)
    y, x = np.unravel_index(int(np.argmax(dist)), dist.shape)
    page = login("anna")
    open_editor(page, view_id)
    page.keyboard.press("c")
    click_at(page, float(x), float(y))
    expect(page.locator("path.draft.kind-object")).to_have_count(1)
    wait_saved(page)
    page.screenshot(path=str(screenshots / "click-to-segment.png"))
    with database.read_session() as session:
        label = session.scalars(select(Label).where(Label.view_id == view_id, Label.kind == LabelKind.object)).one()
        view = session.get(View, view_id)
        assert view is not None
        assert (label.source, label.status) == (LabelSource.prelabel, LabelStatus.draft)
        assert iou(polygon_mask(label.polygon, view.width, view.height), truth) >= 0.85
