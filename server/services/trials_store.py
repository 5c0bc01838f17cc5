"""The placement trials in the catalog (issue 19): open or resume a run, store each trial the runner hands over
(``robot.trial_record.TrialRecord``); :mod:`server.services.trials_views` reads them back.

A run is found by its benchmark, method, perception, model and seed: a re-run with the same parameters continues
the same run and skips what :func:`finished` lists. Every write here happens in the caller's transaction (flushed,
not committed), so that a runner stores a trial and whatever else it records at once.
"""

from __future__ import annotations

import json
import logging
import math
import re
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import Select, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from labeling.vocabulary import BrandFacing, Subset
from robot.trial_record import Method, TrialRecord
from server.blobs import BlobStore
from server.db.enums import DatasetKind
from server.db.models import Dataset, PrelabelModel, Product, Scene, Trial, TrialRun, User
from server.schemas.common import INT32_MAX
from server.services.errors import Conflict, InvalidInput
from server.services.queries import get_or_404
from server.services.validation import checked_transform

log = logging.getLogger(__name__)

PERCEPTIONS = ("truth", "fcn")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
NAME = re.compile(r"^[a-z0-9_-]{1,32}$")  # keyframe moments travel in URLs
SHORT_MAX = 32  # bin and final_place columns


def benchmark_dataset(session: Session, benchmark: str) -> Dataset:
    dataset = session.scalar(select(Dataset).where(Dataset.name == benchmark))
    if dataset is None:
        raise InvalidInput("benchmark", f"no dataset named {benchmark!r}")
    if dataset.kind is not DatasetKind.benchmark:
        raise InvalidInput("benchmark", f"{benchmark!r} is a {dataset.kind.value} dataset, not a benchmark")
    return dataset


def _method(method: Method | str) -> Method:
    try:
        return Method(method)
    except ValueError:
        raise InvalidInput("method", f"one of {', '.join(m.value for m in Method)}, got {method!r}") from None


def _seed(seed: int, field: str = "seed") -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= INT32_MAX:
        raise InvalidInput(field, f"an integer in [0, {INT32_MAX}], got {seed!r}")
    return seed


def _json_value(value: Any, field: str) -> Any:
    """``value`` as plain JSON (numpy scalars and tuples become floats and lists); NaN and infinity refused."""
    try:
        return json.loads(json.dumps(value, allow_nan=False, default=_plain))
    except (TypeError, ValueError) as exc:
        raise InvalidInput(field, f"is not finite JSON: {exc}") from None


def _plain(value: Any) -> Any:
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON")


def _run_query(dataset_id: int, method: Method, perception: str, model_id: int | None, seed: int) -> Select[TrialRun]:
    stmt = select(TrialRun).where(
        TrialRun.dataset_id == dataset_id,
        TrialRun.method == method,
        TrialRun.perception == perception,
        TrialRun.seed == seed,
    )
    # "= NULL" matches nothing: a run without a model is found with IS NULL
    model = TrialRun.model_id.is_(None) if model_id is None else TrialRun.model_id == model_id
    return stmt.where(model).order_by(TrialRun.id)


def open_run(
    session: Session,
    benchmark: str,
    method: Method | str,
    perception: str,
    model_id: int | None,
    seed: int,
    cell: Mapping[str, Any] | None,
    user: User | None,
) -> TrialRun:
    """The run of ``method`` with ``perception`` ("truth" or "fcn"; the FCN's brand-name model ``model_id``) and
    ``seed`` on benchmark dataset ``benchmark``: the existing one (a re-run continues it) or a new one.

    ``cell`` is the cell description's name and parameters; a run found with another cell is refused, as one
    run's trials must come from one cell. Flushed, not committed.
    """
    dataset = benchmark_dataset(session, benchmark)
    chosen = _method(method)
    if perception not in PERCEPTIONS:
        raise InvalidInput("perception", f"one of {', '.join(PERCEPTIONS)}, got {perception!r}")
    if model_id is not None:
        if perception == "truth":
            raise InvalidInput("model_id", "ground-truth perception uses no model")
        if session.get(PrelabelModel, model_id) is None:
            raise InvalidInput("model_id", f"model {model_id} does not exist")
    _seed(seed)
    cell_json = None if cell is None else _json_value(dict(cell), "cell")
    stmt = _run_query(dataset.id, chosen, perception, model_id, seed)
    run = session.scalars(stmt).first()
    if run is None:
        run = TrialRun(
            dataset_id=dataset.id,
            method=chosen,
            perception=perception,
            model_id=model_id,
            seed=seed,
            cell=cell_json,
            created_by_id=user.id if user else None,
        )
        try:
            with session.begin_nested():
                session.add(run)
                session.flush()
        except IntegrityError:
            # another process opened the same run between our look-up and insert: continue that one
            found = session.scalars(stmt).first()
            if found is None:
                raise
            run = found
        else:
            log.info(
                "trial run %d: %s, %s perception, seed %d on %s", run.id, chosen.value, perception, seed, benchmark
            )
            return run
    if cell_json is not None and run.cell is not None and run.cell != cell_json:
        raise InvalidInput(
            "cell", f"run {run.id} with these parameters ran in cell {run.cell.get('name')!r}; start another seed"
        )
    if run.cell is None and cell_json is not None:
        run.cell = cell_json
    log.info("trial run %d resumed (%d trial(s) stored)", run.id, len(finished(session, run.id)))
    return run


def finish_run(session: Session, run_id: int) -> TrialRun:
    """Mark run ``run_id`` finished now (a resumed run that finishes again gets the later time). Flushed."""
    run = get_run(session, run_id)
    run.finished_at = datetime.now(UTC)
    session.flush()
    return run


def get_run(session: Session, run_id: int) -> TrialRun:
    return get_or_404(session, TrialRun, run_id, "trial run")


def finished(session: Session, run_id: int) -> set[tuple[int, int, bool]]:
    """The (scene id, object instance, retry) of every trial run ``run_id`` has stored: what a resumed run skips."""
    rows = session.execute(select(Trial.scene_id, Trial.instance, Trial.retry).where(Trial.run_id == run_id))
    return {(scene_id, instance, bool(retry)) for scene_id, instance, retry in rows}


def _short(value: str | None, field: str, *, required: bool) -> str | None:
    if value is None:
        if required:
            raise InvalidInput(field, "is required")
        return None
    if not isinstance(value, str) or (required and not value) or len(value) > SHORT_MAX:
        raise InvalidInput(field, f"a name of 1 to {SHORT_MAX} characters, got {value!r:.60}")
    return value


def _traces(traces: Mapping[str, Sequence[Sequence[float]]]) -> dict[str, list[list[float]]]:
    out: dict[str, list[list[float]]] = {}
    for name, rows in traces.items():
        if not isinstance(name, str) or not 0 < len(name) <= 64:
            raise InvalidInput("traces", f"a trace's name is 1 to 64 characters, got {name!r:.80}")
        checked: list[list[float]] = []
        for i, row in enumerate(rows):
            try:
                values = [float(v) for v in row]
            except (TypeError, ValueError):
                raise InvalidInput(f"traces.{name}[{i}]", "a row of numbers") from None
            if not values or not all(math.isfinite(v) for v in values):
                raise InvalidInput(f"traces.{name}[{i}]", f"a non-empty row of finite numbers, got {values!r:.80}")
            checked.append(values)
        out[name] = checked
    return out


def _seconds(seconds: Mapping[str, float]) -> dict[str, float]:
    out: dict[str, float] = {}
    for state, value in seconds.items():
        s = float(value)
        if not isinstance(state, str) or not math.isfinite(s) or s < 0:
            raise InvalidInput(f"seconds.{state}", f"wall seconds ≥ 0, got {value!r}")
        out[state] = s
    return out


def _transitions(record: TrialRecord) -> list[dict[str, Any]]:
    rows = _json_value(record.transitions_json(), "transitions")
    for i, row in enumerate(rows):
        if not isinstance(row.get("t_s"), int | float) or row["t_s"] < 0:
            raise InvalidInput(f"transitions[{i}].t_s", f"seconds ≥ 0 since the trial began, got {row.get('t_s')!r}")
    return list(rows)


def _keyframes(blobs: BlobStore, keyframes: Mapping[str, bytes]) -> dict[str, str]:
    digests: dict[str, str] = {}
    for moment, data in keyframes.items():
        if not isinstance(moment, str) or not NAME.match(moment):
            raise InvalidInput("keyframes", f"a moment is 1 to 32 of a-z, 0-9, _ and -, got {moment!r:.60}")
        if not isinstance(data, bytes) or not data.startswith(PNG_MAGIC):
            raise InvalidInput(f"keyframes.{moment}", "PNG bytes expected")
        digests[moment] = blobs.put(data)
    return digests


def _trial_key(scene: Scene, instance: int, retry: bool) -> str:
    return f"scene {scene.name!r} object {instance}" + (" (retry)" if retry else "")


def _checked_target(session: Session, run: TrialRun, scene_id: int, product_id: int, record: TrialRecord) -> Scene:
    """The record's scene and object, checked against run ``run``'s benchmark and what the catalog says of them."""
    if record.method != run.method:
        raise InvalidInput("method", f"run {run.id} is a {run.method.value} run, the record {record.method.value}")
    if record.perception != run.perception:
        raise InvalidInput("perception", f"run {run.id} perceives by {run.perception}, the record {record.perception}")
    scene = session.get(Scene, scene_id)
    if scene is None or scene.dataset_id != run.dataset_id:
        raise InvalidInput("scene_id", f"scene {scene_id} is not a scene of run {run.id}'s benchmark")
    if record.scene != scene.name:
        raise InvalidInput("scene", f"the record is of scene {record.scene!r}, scene {scene_id} is {scene.name!r}")
    if scene.subset is None or record.subset != scene.subset.value:
        subset = scene.subset.value if scene.subset else None
        raise InvalidInput("subset", f"scene {scene.name!r} is of subset {subset}, the record says {record.subset!r}")
    obj = next((o for o in scene.objects if o.instance == record.instance), None)
    if obj is None:
        raise InvalidInput("instance", f"scene {scene.name!r} has no object {record.instance}")
    if obj.product_id != product_id:
        raise InvalidInput("product_id", f"object {record.instance} of {scene.name!r} is product {obj.product_id}")
    slug = session.scalar(select(Product.slug).where(Product.id == product_id))
    if slug != record.product_slug:
        raise InvalidInput("product_slug", f"product {product_id} is {slug!r}, the record says {record.product_slug!r}")
    if obj.brand_facing is not None and obj.brand_facing.value != record.brand_facing:
        raise InvalidInput(
            "brand_facing",
            f"the benchmark has {obj.brand_facing.value} for this object, the record {record.brand_facing}",
        )
    return scene


def store_trial(
    session: Session, blobs: BlobStore, run: TrialRun, scene_id: int, product_id: int, record: TrialRecord
) -> Trial:
    """Store ``record``, a trial of ``run`` on object ``record.instance`` of benchmark scene ``scene_id``
    (product ``product_id``), in the caller's transaction (flushed, not committed); its key frames' PNG bytes go
    to ``blobs`` first. A trial already stored for that object (first attempt or retry) is refused with
    :class:`Conflict`, never duplicated; a retry needs the object's failed first attempt in the run.
    """
    scene = _checked_target(session, run, scene_id, product_id, record)
    _seed(record.seed, "record.seed")
    retry = bool(record.retry)
    key = Trial.run_id == run.id, Trial.scene_id == scene_id, Trial.instance == record.instance
    stored = {bool(r): ok for r, ok in session.execute(select(Trial.retry, Trial.succeeded).where(*key))}
    if retry in stored:
        raise Conflict(f"run {run.id} already has the trial of {_trial_key(scene, record.instance, retry)}")
    if retry and stored.get(False) is not False:
        why = "was placed" if stored.get(False) else "has no first attempt stored"
        raise InvalidInput("retry", f"{_trial_key(scene, record.instance, False)} {why}: nothing to retry")
    final_pose = checked_transform(_json_value(record.final_T_world_obj, "final_T_world_obj"), "final_T_world_obj")
    trial = Trial(
        run_id=run.id,
        scene_id=scene_id,
        instance=record.instance,
        product_id=product_id,
        subset=Subset(record.subset),
        brand_facing=BrandFacing(record.brand_facing),
        bin=_short(record.bin, "bin", required=True),
        retry=retry,
        attempted=record.attempted,
        outcomes=record.outcomes_json(),
        succeeded=record.succeeded,
        transitions=_transitions(record),
        traces=_traces(record.traces),
        seconds=_seconds(record.seconds),
        sim_seconds=float(record.sim_seconds),
        final_T_world_obj=final_pose,
        final_place=_short(record.final_place, "final_place", required=False),
        failure=record.failure,
        keyframes=_keyframes(blobs, record.keyframes),
        seed=record.seed,
    )
    try:
        with session.begin_nested():  # a refused row leaves the caller's transaction usable
            session.add(trial)
            session.flush()
    except IntegrityError:
        # a concurrent writer stored the same trial after the look-up above
        raise Conflict(f"run {run.id} already has the trial of {_trial_key(scene, record.instance, retry)}") from None
    return trial
