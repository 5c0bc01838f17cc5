"""A fake Robotiq Grippers URCap socket server (a 2F-85 behind it), run as its own process by the tests:

    python -m tests.robot.fake_urcap HOST PORT [--object-at POS] [--log FILE] [--activation-s S]
        [--start-pos POS] [--fault VAR:KIND ...]

It speaks the URCap's ASCII protocol (see :mod:`robot.robotiq`): ``SET VAR n ...`` answered ``ack``, ``GET VAR``
answered ``VAR n``, no line ends on answers. It keeps the registers ACT, GTO, ATR, MOD, POS (the request, echoed as
PRE), SPE, FOR and derives STA, OBJ, FLT and the fingers' position: ``SET ACT 0`` resets (STA 0), ``SET ACT 1``
activates (STA 1 for ``--activation-s``, then 3); with STA 3 and GTO 1 a position request moves the fingers at the
commanded speed (SPE 0–255: 20–150 mm/s, 227 counts over the 85 mm stroke) between the stops at 3 (open) and 230
(closed), OBJ 0 while they move, 3 when they arrive. ``--object-at POS`` puts an object between the pads: closing
stops there with OBJ 2 (a grasp detected). A request without activation moves nothing and sets FLT 7 (STA 0) or 5
(still activating), as the gripper does.

``--log FILE`` appends every command line received, as received. ``--fault VAR:KIND`` spoils the answers to
``GET VAR``: ``malformed`` (``VAR ?!``), ``silent`` (no answer) or ``hangup`` (the connection closed). Prints
``ready`` once listening.
"""

from __future__ import annotations

import argparse
import socket
import sys
import threading
import time
from pathlib import Path

OPEN, CLOSED = 3.0, 230.0  # the fingers' stops (counts)
STROKE_MM = 85.0
SPEED_MM_S = (20.0, 150.0)
WRITABLE = {"ACT", "GTO", "ATR", "ADR", "MOD", "POS", "SPE", "FOR"}
READABLE = WRITABLE | {"STA", "PRE", "OBJ", "FLT"}


class Gripper:
    """The registers and the fingers' motion, evaluated lazily at the time of each command."""

    def __init__(self, object_at: float | None, activation_s: float, start_pos: float) -> None:
        self.object_at = object_at
        self.activation_s = activation_s
        self.regs = {name: 0 for name in WRITABLE}
        self.pre = 0
        self.flt = 0
        self.active_at: float | None = None  # when activation completes
        # the current motion: from x0 at t0 toward stop at rate (counts/s); ``blocked``: the stop is the object
        self.x0, self.t0, self.stop, self.rate, self.blocked = start_pos, 0.0, start_pos, 1.0, False
        self.lock = threading.Lock()

    def sta(self, now: float) -> int:
        if self.active_at is None:
            return 0
        return 3 if now >= self.active_at else 1

    def position(self, now: float) -> float:
        travelled = self.rate * max(0.0, now - self.t0)
        span = self.stop - self.x0
        return self.stop if abs(span) <= travelled else self.x0 + travelled * (1 if span > 0 else -1)

    def obj(self, now: float) -> int:
        if self.position(now) != self.stop:
            return 0
        return 2 if self.blocked else 3

    def _start(self, now: float) -> None:
        x = self.position(now)
        target = min(CLOSED, max(OPEN, float(self.pre)))
        self.blocked = False
        if self.object_at is not None and x <= self.object_at < target:  # closing onto the object
            target, self.blocked = self.object_at, True
        mm_s = SPEED_MM_S[0] + (SPEED_MM_S[1] - SPEED_MM_S[0]) * self.regs["SPE"] / 255
        self.x0, self.t0, self.stop, self.rate = x, now, target, mm_s * (CLOSED - OPEN) / STROKE_MM

    def _freeze(self, now: float) -> None:
        x = self.position(now)
        self.x0, self.t0, self.stop, self.blocked = x, now, x, False

    def set(self, pairs: dict[str, int], now: float) -> None:
        if "ACT" in pairs:
            if pairs["ACT"] == 0:
                self._freeze(now)
                self.active_at, self.flt = None, 0
                self.regs["GTO"] = 0
            elif self.active_at is None:
                self.active_at = now + self.activation_s
        self.regs.update({k: v for k, v in pairs.items() if k != "ACT"})
        self.regs["ACT"] = pairs.get("ACT", self.regs["ACT"])
        if "POS" in pairs:
            self.pre = pairs["POS"]
        if self.regs["GTO"] == 1 and pairs.keys() & {"POS", "SPE", "FOR", "GTO"}:
            sta = self.sta(now)
            if sta == 3:
                self._start(now)
            else:
                self.flt = 5 if sta == 1 else 7
        elif "GTO" in pairs and pairs["GTO"] == 0:
            self._freeze(now)

    def get(self, name: str, now: float) -> int:
        if name == "STA":
            return self.sta(now)
        if name == "PRE":
            return self.pre
        if name == "OBJ":
            return self.obj(now)
        if name == "FLT":
            return self.flt
        if name == "POS":
            return round(self.position(now))
        return self.regs[name]


class Server:
    def __init__(self, gripper: Gripper, log: Path | None, faults: dict[str, str]) -> None:
        self.gripper, self.log, self.faults = gripper, log, faults

    def answer(self, line: str) -> str | None:
        """The answer to one command line; None: say nothing; raises ConnectionAbortedError to hang up."""
        words = line.split()
        now = time.monotonic()
        with self.gripper.lock:
            if len(words) == 2 and words[0] == "GET" and words[1] in READABLE:
                name = words[1]
                fault = self.faults.get(name)
                if fault == "silent":
                    return None
                if fault == "hangup":
                    raise ConnectionAbortedError(name)
                if fault == "malformed":
                    return f"{name} ?!"
                return f"{name} {self.gripper.get(name, now)}"
            if len(words) >= 3 and len(words) % 2 == 1 and words[0] == "SET":
                pairs: dict[str, int] = {}
                for name, value in zip(words[1::2], words[2::2], strict=True):
                    if name not in WRITABLE or not value.isdigit() or int(value) > 255:
                        return "?"
                    pairs[name] = int(value)
                self.gripper.set(pairs, now)
                return "ack"
        return "?"

    def serve(self, conn: socket.socket) -> None:
        buffer = b""
        try:
            while chunk := conn.recv(1024):
                buffer += chunk
                while b"\n" in buffer:
                    raw, buffer = buffer.split(b"\n", 1)
                    line = raw.decode("ascii", errors="replace").strip()
                    if self.log is not None:
                        with self.log.open("a") as out:
                            out.write(line + "\n")
                    reply = self.answer(line)
                    if reply is not None:
                        conn.sendall(reply.encode("ascii"))  # no line end, as the URCap answers
        except (OSError, ConnectionAbortedError):
            pass
        finally:
            conn.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("host")
    parser.add_argument("port", type=int)
    parser.add_argument("--object-at", type=float, default=None)
    parser.add_argument("--log", type=Path, default=None)
    parser.add_argument("--activation-s", type=float, default=0.2)
    parser.add_argument("--start-pos", type=float, default=OPEN)
    parser.add_argument("--fault", action="append", default=[], help="VAR:malformed|silent|hangup")
    args = parser.parse_args()
    faults: dict[str, str] = {}
    for spec in args.fault:
        name, _, kind = spec.partition(":")
        if name not in READABLE or kind not in {"malformed", "silent", "hangup"}:
            raise SystemExit(f"--fault: VAR:malformed|silent|hangup with VAR one of {sorted(READABLE)}, got {spec!r}")
        faults[name] = kind
    server = Server(Gripper(args.object_at, args.activation_s, args.start_pos), args.log, faults)
    listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    listener.bind((args.host, args.port))
    listener.listen(4)
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    while True:
        conn, _ = listener.accept()
        threading.Thread(target=server.serve, args=(conn,), daemon=True).start()


if __name__ == "__main__":
    main()
