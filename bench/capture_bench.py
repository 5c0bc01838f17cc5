"""Simulated capture speed: views/s of a 31-view session over a tote of 3 settled demo products (640 × 480, pose
noise, synth's automatic labels on every view), once consuming the session's records alone and once writing each
view into a SQLite catalog in its own transaction. Target on a 2-core machine: a 31-view scene in ≤ 10 s.

    python bench/capture_bench.py [--objects 3] [--drop-rate 0.0]
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from demo_db import demo_db

from capture.cell import Cell
from capture.plan import plan_views
from capture.session import run_session
from capture.sim import SimArm, SimCamera, synth_scene
from server.db.models import User
from server.services.capture import SimCaptureRequest, capture_sim_scene
from server.services.synthetic import load_catalog
from synth.gl import release_contexts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--objects", type=int, default=3)
    parser.add_argument("--drop-rate", type=float, default=0.0)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    print(f"cores: {os.cpu_count()}")
    with tempfile.TemporaryDirectory() as tmp:
        db, blobs, user_id = demo_db(Path(tmp), "capture")
        with db.read_session() as session:
            user = session.get(User, user_id)
            assert user is not None
            session.expunge(user)
            catalog = load_catalog(session, blobs)
        cell = Cell()
        start = time.perf_counter()
        scene, _ = synth_scene(catalog, 0, args.objects, cell.tote_size_mm)
        plan = plan_views(cell)
        rng = np.random.default_rng(0)
        arm = SimArm(cell.home_joints, rng, pose_noise_mm=0.5, pose_noise_deg=0.1)
        camera = SimCamera(scene, arm, cell, rng, drop_rate=args.drop_rate)
        try:
            views = list(run_session(plan, arm, camera, labeller=camera.auto_labels))
        finally:
            camera.close()
            release_contexts()
        elapsed = time.perf_counter() - start
        print(f"session alone:      {len(views)} views in {elapsed:.1f} s, {len(views) / elapsed:.1f} views/s")
        request = SimCaptureRequest("bench", "scene-0", objects=args.objects, drop_rate=args.drop_rate)
        with db.write_session() as session:
            start = time.perf_counter()
            report = capture_sim_scene(session, blobs, request, user)
            elapsed = time.perf_counter() - start
        n = report.views_taken + len(report.missing)
        print(f"written to SQLite:  {n} views in {elapsed:.1f} s, {n / elapsed:.1f} views/s")
        db.dispose()


if __name__ == "__main__":
    main()
