"""Running the placement trials of a benchmark on the real cell (:mod:`robot.real_trials`): the same plan of one
trial per benchmark object as in the simulation (:func:`server.services.trials_run.plan_jobs`), scene after scene,
each laid out by the operator; every trial is stored the moment it ends, in its own transaction — a real trial is
not replayed, so a run that is stopped (the operator, a protective stop, a lost connection) keeps all it finished,
and a re-run continues with what is left of the scene it was in (the operator lays out only those objects).

The hardware comes from the cell description file (:func:`open_hardware`: ur-rtde arms, the Robotiq URCap, the
vacuum on the UR3's IO, RealSense cameras); perception is the brand-name FCN (a real camera has no ground truth).
Units: seconds; poses in millimetres in the cell's world frame.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session

from capture.backends import open_camera
from capture.ur_rtde import URRTDEArm
from robot.backends import open_arm, open_gripper, open_suction
from robot.cell_file import SIM
from robot.cell_spec import CellDescription
from robot.hardware import BackendUnavailable
from robot.operator import Operator
from robot.perception import Perceiver
from robot.real_cell import CellCameras, CellSuction, RealCell
from robot.real_trials import PerceiverFor, run_real_scene
from robot.robotiq import RobotiqGripper
from robot.sim_layout import SimCellLayout
from robot.vacuum import RTDEVacuum
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import Trial, TrialRun, User
from server.services.errors import InvalidInput
from server.services.robot_cell import cell_catalog, scene_cell_objects
from server.services.trials_run import Progress, TrialsRequest, TrialsRunReport, plan_jobs
from server.services.trials_store import finish_run, open_run, store_trial

log = logging.getLogger(__name__)


@dataclass
class RealHardware:
    """The real cell opened from its file, and how to close it all."""

    cell: RealCell
    cameras: CellCameras
    close: Callable[[], None]


def real_arms(description: CellDescription) -> list[str]:
    """The roles of the description's arms that are real (``ur-rtde://HOST``)."""
    return [role for role, arm in description.arms.items() if arm.backend != SIM]


@contextlib.contextmanager
def open_hardware(description: CellDescription) -> Iterator[RealHardware]:
    """Open every device of a real cell's description (both arms, the gripper, the cup, the fixed camera and the one
    over the uncluttered tote where the file gives it); a device that cannot be reached is
    :class:`robot.hardware.BackendUnavailable` naming it, and what was opened is closed."""
    simulated = [role for role in description.arms if role not in real_arms(description)]
    if simulated:
        raise InvalidInput("cell", f"arms.{simulated[0]}.backend is {SIM!r}: trials on a real cell need both arms real")
    if description.camera.backend == SIM:
        raise InvalidInput("cell", "camera.backend is 'sim': a real cell needs its RealSense (realsense:SERIAL)")
    with contextlib.ExitStack() as stack:
        arms: dict[str, URRTDEArm] = {}
        for role in ("ur5", "ur3"):
            arm = open_arm(description, role)
            assert isinstance(arm, URRTDEArm)
            stack.callback(arm.close)
            arms[role] = arm
        gripper = open_gripper(description)
        assert isinstance(gripper, RobotiqGripper)
        stack.callback(gripper.disconnect)
        cup = open_suction(description)
        assert isinstance(cup, RTDEVacuum)
        stack.callback(cup.close)
        views = []
        for spec in (description.camera, description.uncluttered_camera):
            if spec is None:
                continue
            try:
                camera = open_camera(spec.backend)
            except (RuntimeError, ValueError) as exc:
                raise BackendUnavailable(f"camera {spec.backend}: {exc}") from None
            stack.callback(camera.close)
            views.append((camera, spec.T_world_cam))
        gripper.activate()
        layout = SimCellLayout.from_cell(description)
        cell = RealCell(layout, arms["ur5"], arms["ur3"], gripper, CellSuction(cup))
        cameras = CellCameras(views)
        yield RealHardware(cell, cameras, stack.close)


def real_cell(description: CellDescription) -> dict[str, object]:
    """What a real run stores as its cell: a simulated run of the same parameters is another cell's."""
    return {"name": description.name, "real": True}


def _open_run(session: Session, request: TrialsRequest, description: CellDescription, user: User | None) -> TrialRun:
    """The real run of ``request`` (found or new; flushed): refused where its parameters ran in another cell."""
    return open_run(
        session,
        request.benchmark,
        request.method,
        request.perception,
        request.model_id,
        request.seed,
        real_cell(description),
        user,
    )


def prepare_real_run(
    db: Database, blobs: BlobStore, request: TrialsRequest, description: CellDescription
) -> PerceiverFor:
    """Everything about a real run that can be refused before the hardware is opened (opening it activates the
    gripper: its fingers move): the request itself, one worker, FCN perception, the benchmark and its scenes, the
    models; returns the FCN perceiver the run then uses."""
    request.check()
    if request.workers != 1:
        raise InvalidInput("workers", "a real cell runs one trial at a time")
    if request.perception != "fcn":
        raise InvalidInput("perception", "a real camera has no ground truth: use 'fcn' with the brand-name model")
    from server.services.robot_perception import fcn_perceiver

    assert request.model_id is not None  # request.check: fcn perception names its model
    with db.read_session() as session:
        plan_jobs(session, request, [b.name for b in description.shelf.bins])
        fcn: Perceiver = fcn_perceiver(session, blobs, request.model_id, request.object_model_id)
    with db.write_session() as session:  # a run of these parameters in another cell is refused; nothing is kept
        _open_run(session, request, description, None)
        session.rollback()
    return lambda slugs: fcn  # the FCN names products itself


def _stored(session: Session, run_id: int) -> dict[tuple[int, int, bool], tuple[bool, bool]]:
    """Run ``run_id``'s stored trials: (scene id, instance, retry) → (placed, attempted)."""
    rows = session.execute(
        select(Trial.scene_id, Trial.instance, Trial.retry, Trial.succeeded, Trial.attempted).where(
            Trial.run_id == run_id
        )
    )
    return {(sid, i, bool(r)): (bool(ok), bool(tried)) for sid, i, r, ok, tried in rows}


def run_real_trials(
    db: Database,
    blobs: BlobStore,
    request: TrialsRequest,
    user: User | None,
    description: CellDescription,
    hardware: RealHardware,
    operator: Operator,
    perceiver_for: PerceiverFor | None = None,
    progress: Progress | None = None,
) -> TrialsRunReport:
    """Run (or continue) the trials of ``request`` on the real cell of ``description`` (opened: ``hardware``),
    ``operator`` laying out the scenes and confirming the places; every trial stored as it ends. ``perceiver_for``:
    the perceiver of a scene's products (None: the request's FCN models)."""
    request.check()
    if request.workers != 1:
        raise InvalidInput("workers", "a real cell runs one trial at a time")
    if perceiver_for is None and request.perception != "fcn":
        raise InvalidInput("perception", "a real camera has no ground truth: use 'fcn' with the brand-name model")
    started = time.perf_counter()
    bins = [b.name for b in description.shelf.bins]
    with db.write_session() as session:
        run_id = _open_run(session, request, description, user).id
        jobs = plan_jobs(session, request, bins)
        stored = _stored(session, run_id)
        catalog = {slug: p.geometry for slug, p in cell_catalog(session, blobs).items()}
        session.commit()
    if perceiver_for is None:
        perceiver_for = prepare_real_run(db, blobs, request, description)
    operator.begin(run_id)
    total = sum(len(j.specs) for j in jobs)
    counts = {"ran": 0, "placed": 0, "retried": 0, "skipped": sum(1 for key in stored if not key[2])}
    first_done = counts["skipped"]
    for job in jobs:
        done = {(i, r): placed for (scene_id, i, r), (placed, _) in stored.items() if scene_id == job.scene_id}
        unretried = [
            i for (scene_id, i, r), (placed, tried) in stored.items()
            if scene_id == job.scene_id and not r and tried and not placed and (i, True) not in done
        ]  # fmt: skip
        if all((s.instance, False) in done for s in job.specs) and not (request.retry and unretried):
            continue
        with db.read_session() as session:
            objects = scene_cell_objects(session, blobs, request.benchmark, job.scene)
        products = dict(job.product_ids)
        for record in run_real_scene(
            hardware.cell,
            hardware.cameras,
            objects,
            job.specs,
            description,
            perceiver_for,
            catalog,
            operator,
            done=done,
            retry=request.retry,
            keyframes=request.keyframes,
        ):
            with db.write_session() as session:
                row = session.get(TrialRun, run_id)
                assert row is not None
                store_trial(session, blobs, row, job.scene_id, products[record.instance], record)
                session.commit()  # durable at once: a real trial is not run twice
            counts["ran"] += not record.retry
            counts["retried"] += record.retry and record.attempted  # a declined retry is stored, not run
            counts["placed"] += record.succeeded
            first_done += not record.retry
            if progress is not None:
                outcome = "placed" if record.succeeded else (record.failure or "failed")
                progress(first_done, total, f"{job.scene} object {record.instance}: {outcome}")
    with db.write_session() as session:
        finish_run(session, run_id)
        session.commit()
    return TrialsRunReport(
        run_id, counts["ran"], counts["skipped"], counts["retried"], counts["placed"], time.perf_counter() - started
    )
