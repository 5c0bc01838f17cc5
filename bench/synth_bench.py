"""Synthetic generation speed: fully annotated base views per second at 640 × 480 (render, code pass,
visible fractions, polygons, PNG, written to the database), for 1, 3 and 7 objects with 1 and 2 workers, and
the time for the paper's 43,200-image virtual set (200 scenes × 54 views × 4 augmentations) projected from a
measured run of ≥ 10 scenes. Target on a 2-core machine: ≥ 20 base views/s with 2 workers, the set in ≤ 15 min.
No ratio to BlenderProc / Cycles is printed: BlenderProc is not installed here, and a ratio to a figure that was
never run in the same bench would not be a measurement.

    python bench/synth_bench.py [--scenes 10] [--views 54]
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import time
from pathlib import Path

from demo_db import demo_db

from server.db.models import User
from server.services.synthetic import generate
from synth.generate import GenerateRequest

PAPER_SCENES, PAPER_VIEWS, PAPER_AUGMENTED = 200, 54, 4


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--views", type=int, default=54)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    print(f"cores: {os.cpu_count()}")
    with tempfile.TemporaryDirectory() as tmp:
        db, blobs, user_id = demo_db(Path(tmp), "synth")
        with db.read_session() as session:
            user = session.get(User, user_id)
            assert user is not None
            session.expunge(user)
        for objects in (1, 3, 7):
            for workers in (1, 2):
                request = GenerateRequest(
                    f"o{objects}-w{workers}", args.scenes, args.views, objects, augment=False, workers=workers
                )
                with db.write_session() as session:
                    start = time.perf_counter()
                    report = generate(session, blobs, request, user)
                    elapsed = time.perf_counter() - start
                rate = report.views_written / elapsed
                print(f"annotated base views/s, {objects} objects, {workers} workers: {rate:.1f} views/s")
        with db.write_session() as session:
            request = GenerateRequest("augmented", args.scenes, args.views, 3, augment=True, workers=2)
            start = time.perf_counter()
            generate(session, blobs, request, user)
            per_view = (time.perf_counter() - start) / (args.scenes * args.views)  # a base view and its 4 children
        db.dispose()
    projected_min = PAPER_SCENES * PAPER_VIEWS * per_view / 60
    print(f"projected 43,200-image virtual set (3 objects, 2 workers, with augmentation): {projected_min:.1f} min")


if __name__ == "__main__":
    main()
