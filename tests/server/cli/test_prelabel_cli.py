"""``textpnp prelabel`` end to end: train, list, run, import; the brand-name segmenter's maps scored by Table II."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from sqlalchemy import select

from labeling.criteria import is_visible_brandname
from labeling.vocabulary import LabelKind, LabelSource
from server.db.engine import Database
from server.db.enums import ReviewStatus, Role
from server.db.models import Label, User, View
from server.schemas.views import ReviewIn
from server.services.review import review_view
from tests.conftest import Run

# the services and API tests run these paths on both backends; here the command line is what is tested
pytestmark = pytest.mark.sqlite_only


def test_train_and_list(textpnp: Run, single_dataset: int) -> None:
    trained = textpnp("prelabel", "train", "--dataset", "single", "--kind", "object", "--steps", "6")
    # 10% of the 6 scenes, at least one, is held out whole: 30 of the 36 views train
    assert "model 1: trained on 30 views" in trained.stdout
    assert "prelabel-train" in trained.stderr  # the progress bar
    listed = json.loads(textpnp("prelabel", "models", "--json").stdout)
    assert [(m["id"], m["kind"]) for m in listed] == [(1, "object")] and listed[0]["labels"] == 30
    printed = re.search(r"held-out IoU (\d\.\d{3})", trained.stdout)
    assert printed is not None and printed.group(1) == f"{listed[0]['heldout_iou']:.3f}"  # the model's own figure
    assert "1 model(s)" in textpnp("prelabel", "models").stdout


def test_import_then_run_resumes(
    textpnp: Run, tmp_path: Path, database: Database, single_dataset: int, object_checkpoint: bytes
) -> None:
    checkpoint = tmp_path / "object.pt"
    checkpoint.write_bytes(object_checkpoint)
    assert (
        "model 1: object model 'mine' imported"
        in textpnp("prelabel", "import", str(checkpoint), "--name", "mine").stdout
    )
    with database.write_session() as session:
        view = session.scalars(select(View).order_by(View.id)).first()
        assert view is not None
        for label in session.scalars(select(Label).where(Label.view_id == view.id, Label.kind == LabelKind.object)):
            session.delete(label)
        session.commit()
    ran = textpnp("prelabel", "run", "--dataset", "single", "--model", "1")
    assert "1 draft label(s) on 1 view(s)" in ran.stdout
    with database.read_session() as session:
        assert set(session.scalars(select(Label.view_id).where(Label.source == LabelSource.prelabel))) == {view.id}
    again = textpnp("prelabel", "run", "--dataset", "single", "--model", "1")
    assert "0 draft label(s) on 0 view(s)" in again.stdout


def test_bad_input_fails_with_the_field(textpnp: Run, tmp_path: Path, single_dataset: int) -> None:
    missing = textpnp("prelabel", "train", "--dataset", "nope", "--kind", "object", check=False)
    assert missing.returncode == 1 and "dataset: no dataset named 'nope'" in missing.stderr
    holdout = textpnp("prelabel", "train", "--dataset", "single", "--kind", "object", "--holdout", "3", check=False)
    assert holdout.returncode == 1 and "holdout: is a fraction in [0, 1)" in holdout.stderr
    corrupt = tmp_path / "broken.pt"
    corrupt.write_bytes(b"\x00" * 64)
    refused = textpnp("prelabel", "import", str(corrupt), "--name", "mine", check=False)
    assert refused.returncode == 1 and "checkpoint: not a readable torch checkpoint" in refused.stderr
    run = textpnp("prelabel", "run", "--dataset", "single", "--model", "7", check=False)
    assert run.returncode == 1 and "model 7" in run.stderr


def test_brandname_segmenter_maps_are_scored_by_table2(
    textpnp: Run, tmp_path: Path, database: Database, single_dataset: int
) -> None:
    with database.write_session() as session:  # the synthetic labels become the benchmark's accepted truth
        reviewer = session.scalars(select(User).where(User.role == Role.reviewer)).first()
        assert reviewer is not None
        for view_id, seen in session.execute(select(View.id, View.labels_revision)).all():
            review_view(session, view_id, reviewer, ReviewIn(status=ReviewStatus.accepted, labels_revision=seen))
    trained = textpnp("prelabel", "train", "--dataset", "single", "--kind", "brandname", "--steps", "4")
    assert "model 1:" in trained.stdout
    out = tmp_path / "maps"
    predicted = textpnp("prelabel", "predict", "--dataset", "single", "--model", "1", "--out", str(out))
    assert "36 class map(s) written" in predicted.stdout
    assert len(list(out.glob("scene-*/*.png"))) == 36
    table = textpnp("eval", "segmentation", "--dataset", "single", "--pred", str(out)).stdout
    with database.read_session() as session:  # Table II counts every brand name at least half visible, any angle
        fractions = session.scalars(select(Label.visible_fraction).where(Label.kind == LabelKind.brandname)).all()
        visible = [f for f in fractions if is_visible_brandname(f)]
    row = next(line for line in table.splitlines() if line.startswith("unknown")).split()
    assert row[1:2] == ["6"] and row[3] == str(len(visible)) and len(visible) > 10
    wrong = textpnp("prelabel", "predict", "--dataset", "single", "--model", "9", "--out", str(out), check=False)
    assert wrong.returncode == 1
