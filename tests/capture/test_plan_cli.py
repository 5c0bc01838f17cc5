"""``textpnp capture plan`` as a user runs it: a real process, its printout and its picture."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from PIL import Image

from tests.conftest import Run

LINE = re.compile(r"^view +(\d+) .*\) +(reachable|UNREACHABLE)(.*)$", re.MULTILINE)


@pytest.mark.sqlite_only
def test_default_plan_prints_31_reachable_views_and_draws_them(textpnp: Run, tmp_path: Path) -> None:
    out = tmp_path / "plan.png"
    done = textpnp("capture", "plan", "--tote", "450,0,-100", "--radius", "350", "--out", str(out))
    views = LINE.findall(done.stdout)
    assert [int(i) for i, _, _ in views] == list(range(31))
    assert all(state == "reachable" for _, state, _ in views)
    assert "31/31 views reachable" in done.stdout
    with Image.open(out) as image:
        assert image.format == "PNG" and image.size == (1200, 900)
        # a picture, not a blank page: the blue of reachable frusta is on it, the red of unreachable ones is not
        colours = {rgb for _, rgb in image.convert("RGB").getcolors(maxcolors=1 << 20) or []}
    assert (0x1F, 0x77, 0xB4) in colours and (0xD6, 0x27, 0x28) not in colours


@pytest.mark.sqlite_only
def test_far_tote_marks_far_views_unreachable_in_print_and_picture(textpnp: Run, tmp_path: Path) -> None:
    out = tmp_path / "far.png"
    done = textpnp("capture", "plan", "--tote", "550,0,-100", "--radius", "400", "--out", str(out))
    views = LINE.findall(done.stdout)
    lost = [(int(i), why) for i, state, why in views if state == "UNREACHABLE"]
    assert len(views) == 31 and 0 < len(lost) < 31
    assert all("out of reach" in why for _, why in lost)
    assert f"{31 - len(lost)}/31 views reachable" in done.stdout
    with Image.open(out) as image:
        colours = {rgb for _, rgb in image.convert("RGB").getcolors(maxcolors=1 << 20) or []}
    assert (0xD6, 0x27, 0x28) in colours


@pytest.mark.sqlite_only
def test_bad_input_is_one_line_naming_the_option(textpnp: Run, tmp_path: Path) -> None:
    for args, expected in (
        (("--tote", "1,2"), "error: --tote: expected three finite numbers"),
        (("--tote", "a,b,c"), "error: --tote: expected X,Y,Z in mm"),
        (("--radius", "-5"), "error: --radius: must be a positive number"),
        (("--out", str(tmp_path / "missing" / "p.png")), "error: --out: folder"),
    ):
        done = textpnp("capture", "plan", *args, check=False)
        assert done.returncode == 1
        assert done.stderr.strip().splitlines()[-1].startswith(expected)
    assert not (tmp_path / "missing").exists()
