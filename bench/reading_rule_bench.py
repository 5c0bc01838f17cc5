"""How many rendered brand names the undirected long-side rule lets through upside down (brand-name paper,
Sec. IV-1: "we do not want the brandname is upside down"), against the reading-direction rule.

Renders scenes with the generator's own code (demo catalog, view sphere), and for every brand-name label counts
those passing |long side| ≤ 45° (the old rule), those of them reading beyond ±90° (upside down), and those
passing |reading direction| ≤ 45° (the rule now). Visible fraction ≥ 50 % in both.

    python bench/reading_rule_bench.py [--scenes 6] [--views 54] [--objects 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from labeling.criteria import meets_brandname_criterion
from labeling.geometry import polygon_rotated_rect
from tests.synthetic import render


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=6)
    parser.add_argument("--views", type=int, default=54)
    parser.add_argument("--objects", type=int, default=3)
    args = parser.parse_args()
    print(f"cores: {os.cpu_count()}")
    with tempfile.TemporaryDirectory() as tmp:
        rendered = render(Path(tmp), scenes=args.scenes, views=args.views, objects=args.objects, seed=0)
    total = long_side = upside_down = reading = 0
    for scene in rendered.scenes:
        for view in scene.views:
            for label in view.labels:
                if label.kind != "brandname" or label.reading_deg is None:
                    continue
                total += 1
                old = meets_brandname_criterion(polygon_rotated_rect(label.parts).angle_deg, label.visible_fraction)
                long_side += old
                upside_down += old and abs(label.reading_deg) > 90
                reading += meets_brandname_criterion(label.reading_deg, label.visible_fraction)
    print(f"brand-name labels: {total} labels")
    print(f"passing the long-side rule: {long_side} labels")
    print(f"of those upside down: {upside_down} labels ({100 * upside_down / max(long_side, 1):.0f} %)")
    print(f"passing the reading-direction rule: {reading} labels")


if __name__ == "__main__":
    main()
