"""``textpnp serve --workers 2``: two API processes share one port, and everything a request needs is in the
database: login limits count failures across both processes, a session opened by one is honoured by the other."""

from __future__ import annotations

import os
import socket
import subprocess
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest

from tests.conftest import TEXTPNP

pytestmark = pytest.mark.live


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (read from /proc, as ps would)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def _serve(tmp_path: Path, db_url: str, *args: str) -> tuple[str, subprocess.Popen[str]]:
    """Start ``textpnp serve *args`` on a free port of its own; returns its URL once it answers."""
    port = _free_port()
    env = {
        **os.environ,
        "TEXTPNP_DATA_DIR": str(tmp_path / "data"),
        "TEXTPNP_DATABASE_URL": db_url,
        "TEXTPNP_LOGIN_FAILURES_PER_USER": "4",
    }
    log = tmp_path / f"serve-{port}.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            [str(TEXTPNP), "serve", "--port", str(port), *args],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=tmp_path,
        )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while True:
        try:
            if httpx.get(f"{url}/login", timeout=2).status_code == 200:
                return url, proc
        except httpx.HTTPError:
            pass
        assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
        time.sleep(0.2)


@pytest.fixture
def servers(tmp_path: Path, db_url: str) -> Iterator[list[tuple[str, subprocess.Popen[str]]]]:
    """``serve --workers 2`` on one port and a plain ``serve`` on another, on the same database: requests to the
    two ports are sure to reach different processes."""
    started = [_serve(tmp_path, db_url, "--workers", "2"), _serve(tmp_path, db_url)]
    yield started
    for _, proc in started:
        proc.terminate()
    for _, proc in started:
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()


def _fresh(url: str) -> httpx.Client:
    """A client on a new connection, so that any API process behind the port may take the request."""
    return httpx.Client(base_url=url, headers={"Origin": url, "Connection": "close"}, timeout=30)


def test_api_processes_share_login_limits_and_sessions(
    servers: list[tuple[str, subprocess.Popen[str]]],
) -> None:
    (multi, multi_proc), (single, _) = servers
    _until_children(multi_proc.pid, 2)
    answers = []
    for i in range(4):  # failures alternate between the processes
        with _fresh(multi if i % 2 else single) as client:
            answers.append(client.post("/login", data={"name": "anna", "password": "wrong"}).status_code)
    assert answers == [401] * 4
    for url in (multi, single):  # the fifth try, right or wrong, is refused by every process
        with _fresh(url) as client:
            limited = client.post("/login", data={"name": "anna", "password": "anna-password"})
        assert limited.status_code == 429 and "too many failed logins for this user" in limited.text
    with _fresh(multi) as client:
        opened = client.post("/login", data={"name": "otto", "password": "otto-password"})
    assert opened.status_code == 303
    cookie = opened.cookies

    def me(i: int) -> tuple[int, str | None]:
        with _fresh(multi if i % 2 else single) as client:
            client.cookies = cookie
            answer = client.get("/api/v1/users/me")
            return answer.status_code, answer.json().get("name")

    with ThreadPoolExecutor(6) as pool:
        seen = list(pool.map(me, range(40)))
    assert set(seen) == {(200, "otto")}  # a session opened by one process is honoured by all
    with _fresh(single) as client:
        client.cookies = cookie
        assert client.post("/logout").status_code == 303
    with _fresh(multi) as client:  # and closed for all
        client.cookies = cookie
        assert client.get("/api/v1/users/me").status_code == 401
    assert len(_children(multi_proc.pid)) >= 2  # --workers 2 still runs its two processes


def _until_children(pid: int, n: int) -> None:
    deadline = time.monotonic() + 60
    while len(_children(pid)) < n:
        assert time.monotonic() < deadline, f"serve --workers {n} started {len(_children(pid))} process(es)"
        time.sleep(0.2)
