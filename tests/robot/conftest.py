"""Fixtures of the simulated dual-arm cell (MuJoCo): one cell per test module, reset by each trial."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from robot.sim_cell import SimCell


@pytest.fixture(scope="module")
def sim_cell() -> Iterator[SimCell]:
    """The paper's cell with an empty tote; trials reset it with their own products."""
    yield SimCell(rng=np.random.default_rng(0))
