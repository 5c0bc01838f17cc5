"""A capture session: the arm taken through a plan's views, a frame grabbed at each, yielded as plain records.

The session stores nothing itself: :func:`record_session` hands each record to a :class:`ViewSink` as soon as it
is taken (``server.services.capture`` writes it into the catalog, one view per transaction; :mod:`capture.upload`
sends it to a remote server); it never imports the server. Faults are handled per view: a dropped frame or a
failed move is retried ``retries`` times, then the view is recorded missing with its reason; a view the plan
cannot reach is recorded missing with the plan's reason; a protective stop pauses the session and asks
``confirm(reason)`` whether to unlock the arm and go on (True) or to stop the session (False), which leaves the
views not yet taken for the next run.

Units: millimetres and radians; ``T_world_cam`` is in the tote frame (synth's world, see :mod:`capture.cell`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from capture.hardware import Arm, ArmError, Camera, FrameDropped, ProtectiveStop
from capture.plan import PlannedView, ViewPlan
from labeling.png import encode_png
from labeling.records import LabelRecord

log = logging.getLogger(__name__)
DEFAULT_RETRIES = 2


@dataclass(frozen=True)
class CapturedView:
    """One view of a session: its index in the plan's capture order, ``T_world_cam`` (mm, tote frame) from the pose
    the arm actually reached, the camera's intrinsics (fx, fy, cx, cy, width, height in px), the colour PNG and the
    16-bit depth PNG (mm), its automatic labels (simulated scenes only); or ``missing=True`` with ``reason`` and no
    images. ``attempts``: moves and grabs tried; ``seconds``: wall time spent on the view."""

    index: int
    T_world_cam: list[list[float]] | None
    intrinsics: dict[str, float]
    colour_png: bytes | None
    depth_png: bytes | None
    labels: tuple[LabelRecord, ...] = ()
    missing: bool = False
    reason: str | None = None
    attempts: int = 0
    seconds: float = 0.0


class SessionStopped(Exception):
    """The operator chose to stop the session at a protective stop; the views not yet taken remain to be taken."""

    def __init__(self, index: int, reason: str) -> None:
        super().__init__(f"session stopped at view {index}: {reason}")
        self.index, self.reason = index, reason


Confirm = Callable[[str], bool]
Labeller = Callable[[], tuple[LabelRecord, ...]]


def T_world_cam_now(arm: Arm, plan: ViewPlan) -> NDArray[np.float64]:  # noqa: N802 (frames in names)
    """The camera's pose in the tote frame (mm) from the arm's reported (actual) flange pose."""
    cell = plan.cell
    return np.asarray(np.linalg.inv(cell.T_base_tote) @ arm.actual_tcp_pose() @ cell.T_flange_cam, np.float64)


def run_session(
    plan: ViewPlan,
    arm: Arm,
    camera: Camera,
    *,
    retries: int = DEFAULT_RETRIES,
    skip: Collection[int] = (),
    confirm: Confirm | None = None,
    labeller: Labeller | None = None,
) -> Iterator[CapturedView]:
    """Take the plan's views in capture order, skipping the indices in ``skip`` (views already stored: resume), and
    yield one record per view as soon as it is taken or given up.

    ``retries``: extra tries of a view after a dropped frame or a failed move (a protective stop is no failed try:
    it is asked about). ``confirm(reason)``: asked at a protective stop; None stops the session there. ``labeller``:
    called after a frame was grabbed, returns that frame's automatic labels. Raises :class:`SessionStopped` when the
    operator stops the session.
    """
    if retries < 0:
        raise ValueError(f"retries: must be at least 0, got {retries}")
    done = set(skip)
    intrinsics = {k: float(v) for k, v in camera.intrinsics.as_dict().items()}
    for view in plan.views:
        if view.index in done:
            continue
        start = time.perf_counter()
        if not view.reachable:
            yield CapturedView(
                view.index, None, intrinsics, None, None, missing=True, reason=f"unreachable: {view.reason}"
            )
            continue
        yield _take(view, plan, arm, camera, intrinsics, retries, confirm, labeller, start)


def _take(
    view: PlannedView,
    plan: ViewPlan,
    arm: Arm,
    camera: Camera,
    intrinsics: dict[str, float],
    retries: int,
    confirm: Confirm | None,
    labeller: Labeller | None,
    start: float,
) -> CapturedView:
    attempts = 0
    last_reason = ""
    while attempts <= retries:
        attempts += 1
        try:
            arm.move_pose(view.T_base_flange)
        except ProtectiveStop as exc:
            attempts -= 1  # not the view's fault: the operator decides
            _pause(arm, view.index, str(exc), confirm)
            continue
        except ArmError as exc:
            last_reason = f"move failed: {exc}"
            log.info("view %d: %s (attempt %d of %d)", view.index, last_reason, attempts, retries + 1)
            continue
        try:
            frame = camera.capture()
        except FrameDropped as exc:
            last_reason = f"frame dropped: {exc}"
            log.info("view %d: %s (attempt %d of %d)", view.index, last_reason, attempts, retries + 1)
            continue
        # where the arm says it is now, not where it was sent: the camera saw the scene from there
        T_world_cam = T_world_cam_now(arm, plan)
        labels = labeller() if labeller is not None else ()
        return CapturedView(
            view.index,
            T_world_cam.tolist(),
            intrinsics,
            encode_png(frame.colour),
            encode_png(frame.depth),
            labels,
            attempts=attempts,
            seconds=time.perf_counter() - start,
        )
    reason = f"{last_reason} (gave up after {attempts} attempts)"
    log.warning("view %d missing: %s", view.index, reason)
    return CapturedView(
        view.index,
        None,
        intrinsics,
        None,
        None,
        missing=True,
        reason=reason,
        attempts=attempts,
        seconds=time.perf_counter() - start,
    )


def _pause(arm: Arm, index: int, reason: str, confirm: Confirm | None) -> None:
    """Stop the arm, ask the operator; unlock and go on, or raise :class:`SessionStopped`."""
    arm.stop()
    log.warning("view %d: protective stop: %s", index, reason)
    if confirm is None or not confirm(f"protective stop at view {index}: {reason}"):
        raise SessionStopped(index, reason)
    arm.unlock_protective_stop()


class ViewSink(Protocol):
    """Where a session's views go, one at a time, each stored for good before the next is taken."""

    def write(self, view: CapturedView) -> int:
        """Store one view (a missing one as a row with its reason); returns how many of its labels were refused."""
        ...


@dataclass(frozen=True)
class SessionReport:
    """What a session did: views taken (with images) and recorded missing (index, reason) in this run, views that
    were already stored (skipped), the seconds each view of this run took, the run's wall time (s), the reason it
    was stopped at a protective stop (None: it ran to the end) and the labels the sink refused."""

    views_taken: int
    missing: tuple[tuple[int, str], ...]
    views_skipped: int
    seconds_per_view: tuple[float, ...]
    seconds: float
    stopped: str | None = None
    labels_dropped: int = 0

    @property
    def mean_seconds_per_view(self) -> float:
        return float(np.mean(self.seconds_per_view)) if self.seconds_per_view else 0.0


def record_session(
    plan: ViewPlan,
    arm: Arm,
    camera: Camera,
    sink: ViewSink,
    *,
    skip: Collection[int] = (),
    retries: int = DEFAULT_RETRIES,
    confirm: Confirm | None = None,
    labeller: Labeller | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SessionReport:
    """Run :func:`run_session` and hand each view to ``sink`` as it comes. ``progress(stored, total)`` is called
    once before the first view and after each view is stored. A stop at a protective stop ends the run with
    ``stopped`` set (not an exception); any other error propagates, the views stored so far staying stored."""
    start = time.perf_counter()
    done = set(skip)
    missing: list[tuple[int, str]] = []
    seconds: list[float] = []
    taken = dropped = 0
    stopped = None
    if progress:
        progress(len(done), len(plan.views))
    try:
        for record in run_session(plan, arm, camera, retries=retries, skip=done, confirm=confirm, labeller=labeller):
            dropped += sink.write(record)
            if record.missing:
                missing.append((record.index, record.reason or ""))
            else:
                taken += 1
            seconds.append(record.seconds)
            if progress:
                progress(len(done) + taken + len(missing), len(plan.views))
    except SessionStopped as exc:
        stopped = str(exc)
        log.warning("%s", stopped)
    return SessionReport(
        taken, tuple(missing), len(done), tuple(seconds), time.perf_counter() - start, stopped, dropped
    )
