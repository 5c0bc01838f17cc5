"""Fake hardware peers (a UR controller's RTDE server, the Robotiq URCap socket) run as their own processes by the
tests, each on a loopback address of its own because the real ports are fixed."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Protocol

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def loopback(seed: int, salt: int) -> str:
    """A loopback address 127.a.b.c drawn from ``seed`` (the test's) and ``salt`` (the peer kind's)."""
    a, b, c = (int(x) for x in np.random.default_rng([seed, salt]).integers(1, 255, 3))
    return f"127.{a}.{b}.{c}"


class Launch(Protocol):
    def __call__(self, module: str, port: int, *args: str) -> str: ...


@contextmanager
def peers(nodeid: str, salt: int) -> Iterator[Launch]:
    """Start ``python -m MODULE HOST PORT ARGS…`` peers, each on its own loopback host, waiting for their ``ready``
    line; yields the launcher (it returns the host); stops them all after."""
    procs: list[subprocess.Popen[str]] = []

    def launch(module: str, port: int, *args: str) -> str:
        host = loopback(hash(nodeid) % 2**31 + len(procs), salt)
        command = [sys.executable, "-m", module, host, str(port), *args]
        proc = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(proc)
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.strip() == "ready", proc.stderr.read() if proc.stderr else line
        return host

    try:
        yield launch
    finally:
        for proc in procs:
            proc.terminate()
            proc.communicate(timeout=10)
