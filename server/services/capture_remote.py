"""Capture sessions whose views go to a remote textpnp server through its REST API (``--server URL``), simulated or
with the real cell; the catalog side (and the checks both share) is :mod:`server.services.capture`."""

from __future__ import annotations

import time
from collections.abc import Callable

from sqlalchemy.orm import Session

from capture.cell import Cell
from capture.hardware import Arm, Camera
from capture.session import Confirm
from capture.sim import synth_scene
from capture.upload import RestUploader
from labeling.vocabulary import Environment
from server.blobs import BlobStore
from server.db.enums import DatasetKind
from server.services.capture import (
    CaptureReport,
    RealCaptureRequest,
    SimCaptureRequest,
    capture_report,
    check_names,
    check_sim_request,
    run_real,
    run_sim,
)
from server.services.errors import Conflict, InvalidInput
from server.services.synthetic import load_catalog


def capture_sim_scene_remote(
    session: Session,
    blobs: BlobStore,
    request: SimCaptureRequest,
    uploader: RestUploader,
    *,
    confirm: Confirm | None = None,
    progress: Callable[[int, int], None] | None = None,
    cell: Cell | None = None,
) -> CaptureReport:
    """:func:`capture_sim_scene` with the views sent to a remote server through its REST API (``uploader``).

    The simulated products come from this (the embedded) catalog; the remote server must hold products of the
    same slugs. A scene the remote server already has is resumed with its own seed."""
    check_sim_request(request)
    start = time.perf_counter()
    cell = cell or Cell()
    catalog = load_catalog(session, blobs)
    session.commit()
    if request.objects > len(catalog):
        raise InvalidInput("objects", f"{request.objects} distinct products asked, the catalog has {len(catalog)}")
    dataset_id = uploader.dataset(request.dataset, DatasetKind.virtual_train.value)
    existing = uploader.scene(dataset_id, request.scene)
    seed = request.seed
    if existing is not None:
        if existing.seed is None or existing.environment != Environment.virtual.value:
            raise InvalidInput("scene", f"remote scene {request.scene!r} exists and is no simulated capture")
        seed = existing.seed
    sim_scene, objects = synth_scene(catalog, seed, request.objects, cell.tote_size_mm)
    remote = existing or uploader.create_scene(dataset_id, request.scene, Environment.virtual.value, seed, objects)
    if sorted(remote.objects.items()) != sorted((o.instance, o.product) for o in objects):
        raise Conflict(
            f"remote scene {request.scene!r} holds other objects than seed {seed} settles now", field="scene"
        )
    product_of = uploader.product_ids(remote)
    done = uploader.stored_indices(remote.scene_id)
    sink = uploader.sink(remote.scene_id, product_of)
    report = run_sim(request, cell, seed, done, sim_scene, sink, confirm, progress)
    return capture_report(report, dataset_id, remote.scene_id, start)


def capture_real_scene_remote(
    request: RealCaptureRequest,
    uploader: RestUploader,
    arm: Arm,
    camera: Camera,
    cell: Cell,
    *,
    confirm: Confirm | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> CaptureReport:
    """:func:`capture_real_scene` with the views sent to a remote server through its REST API."""
    check_names(request)
    start = time.perf_counter()
    dataset_id = uploader.dataset(request.dataset, DatasetKind.real_train.value)
    remote = uploader.scene(dataset_id, request.scene)
    if remote is None:
        remote = uploader.create_scene(dataset_id, request.scene, Environment.real.value, None, ())
    elif remote.environment != Environment.real.value:
        raise InvalidInput("scene", f"remote scene {request.scene!r} exists and is no real capture")
    done = uploader.stored_indices(remote.scene_id)
    report = run_real(request, cell, arm, camera, uploader.sink(remote.scene_id, {}), done, confirm, progress)
    return capture_report(report, dataset_id, remote.scene_id, start)
