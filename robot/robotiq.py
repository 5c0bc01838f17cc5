"""The real two-finger gripper: a Robotiq 2F-140 (or 2F-85) driven over the Robotiq Grippers URCap's socket on the UR
controller, and the two models' figures (:class:`GripperModel`), which the simulated gripper and the grasp planner
use too.

The URCap listens on TCP 63352 of the controller and speaks ASCII, one command a line:

- ``SET VAR n [VAR n ...]`` sets registers (values 0–255), answered ``ack``: ``ACT`` (1 activate, 0 reset), ``GTO``
  (1 go to the requested position), ``POS`` (the position request), ``SPE`` (speed), ``FOR`` (force), ``ATR``
  (automatic release);
- ``GET VAR`` reads one, answered ``VAR n``: ``STA`` (0 reset, 1 activating, 3 active), ``PRE`` (the echo of the
  position request), ``POS`` (the fingers' position now), ``OBJ`` (0 moving; 1 stopped on an object while opening;
  2 stopped on an object while closing, the grasp detected; 3 at the requested position, no object), ``FLT`` (fault).

Answers carry no line end: an answer is complete when it parses. The activate sequence is the URCap's own
``rq_reset`` / ``rq_activate_and_wait``: ``SET ACT 0``, ``SET ATR 0``, poll ``GET ACT`` / ``GET STA`` until both are 0,
wait, ``SET ACT 1``, poll until ``ACT`` is 1 and ``STA`` is 3. A motion is ``SET POS p SPE s FOR f GTO 1``, then
``GET PRE`` until it echoes ``p`` (the gripper took the request), then ``GET OBJ`` until it is no longer 0.

Position counts ↔ millimetres: the register is 0 (open) … 255 (closed) on both models, but the fingers' travel ends
before both ends — fully open reads about 3, fully closed (pads touching) about 230 — so the opening between the pads
is linear between those two: the stroke (140 mm on a 2F-140, 85 mm on a 2F-85) at 3 and 0 mm at 230 (0.617 mm a
count on the 2F-140, 0.374 on the 2F-85). The Robotiq 2F ROS driver (Danfoa/robotiq_2finger_grippers, for both
strokes) uses the same 3/230 calibration scaled by the stroke; requests outside that range just drive to the stop.
Speed ``SPE`` 0–255 and force ``FOR`` 0–255 span the model's ranges (2F-140: 30–250 mm/s, 10–125 N; 2F-85: 20–150
mm/s, 20–235 N; the instruction manual's mechanical specifications); this module takes both as fractions in [0, 1].

Errors: no answer in time, a closed connection, an answer that does not parse or says no → :class:`GripperError` with
what was sent and what came back; a refused or unreachable connection → :class:`BackendUnavailable` saying what to
check. Tested against ``tests/robot/fake_urcap.py``, a URCap server in its own process.
"""

from __future__ import annotations

import logging
import re
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from robot.hardware import BackendUnavailable, GripperError

log = logging.getLogger(__name__)

URCAP_PORT = 63352
OPEN_COUNTS = 3  # where a 2F's fingers stop fully open (both models)
CLOSED_COUNTS = 230  # where they meet with nothing between them
OBJ_MOVING, OBJ_OPENING_STOPPED, OBJ_GRIPPED, OBJ_AT_POSITION = 0, 1, 2, 3
STA_ACTIVE = 3
_ANSWER_BYTES = 64


class GripperLinkError(GripperError):
    """The URCap socket itself failed (no answer, the connection closed, a network error): the cell's fault, not a
    command the gripper refused."""


@dataclass(frozen=True)
class GripperModel:
    """A Robotiq 2F model's figures (mm, N, mm/s): ``stroke_mm`` between the pads fully open; the grip force and the
    closing speed over the register's 0–255 (``force_n``, ``speed_mm_s``: at 0 and at 255); the position register's
    stops (``open_counts``, ``closed_counts``); a finger pad's size ``pad_mm``: width (across the closing axis),
    thickness (along it), length (along the approach)."""

    name: str
    stroke_mm: float
    force_n: tuple[float, float]
    speed_mm_s: tuple[float, float]
    pad_mm: tuple[float, float, float]
    open_counts: int = OPEN_COUNTS
    closed_counts: int = CLOSED_COUNTS

    def __post_init__(self) -> None:
        if not self.stroke_mm > 0:
            raise ValueError(f"{self.name}: stroke_mm must be > 0 mm, got {self.stroke_mm}")
        for name in ("force_n", "speed_mm_s"):
            low, high = getattr(self, name)
            if not 0 < low < high:
                raise ValueError(f"{self.name}: {name} must be 0 < low < high, got {getattr(self, name)}")
        if min(self.pad_mm) <= 0:
            raise ValueError(f"{self.name}: pad_mm sizes must be > 0 mm, got {self.pad_mm}")

    def force_at(self, fraction: float) -> float:
        """The grip force (N) at a fraction in [0, 1] of the force register."""
        return self.force_n[0] + fraction * (self.force_n[1] - self.force_n[0])

    def speed_at(self, fraction: float) -> float:
        """The closing speed (mm/s, of the opening) at a fraction in [0, 1] of the speed register."""
        return self.speed_mm_s[0] + fraction * (self.speed_mm_s[1] - self.speed_mm_s[0])


# the instruction manual's mechanical specifications; pads: the standard fingertips (2F-140's ~27 mm wide, 2F-85's 22)
ROBOTIQ_2F_140 = GripperModel("2f-140", 140.0, (10.0, 125.0), (30.0, 250.0), (27.0, 8.0, 38.0))
ROBOTIQ_2F_85 = GripperModel("2f-85", 85.0, (20.0, 235.0), (20.0, 150.0), (22.0, 8.0, 38.0))
GRIPPER_MODELS = {m.name: m for m in (ROBOTIQ_2F_140, ROBOTIQ_2F_85)}
# the cell's gripper: the demo products need up to 130 mm across (a box's 120 mm height plus the 10 mm margin)
DEFAULT_GRIPPER_MODEL = ROBOTIQ_2F_140.name


def gripper_model(name: str) -> GripperModel:
    """The model called ``name`` (``"2f-140"``, ``"2f-85"``); ValueError naming the known ones otherwise."""
    if name not in GRIPPER_MODELS:
        raise ValueError(f"gripper model: one of {', '.join(map(repr, GRIPPER_MODELS))}, got {name!r}")
    return GRIPPER_MODELS[name]


@dataclass(frozen=True)
class Stroke:
    """The map between position counts and the opening between the pads (mm): ``open_counts`` is fully open
    (``stroke_mm``), ``closed_counts`` is closed (0 mm), linear between. The default is the 2F-140's."""

    open_counts: int = OPEN_COUNTS
    closed_counts: int = CLOSED_COUNTS
    stroke_mm: float = ROBOTIQ_2F_140.stroke_mm

    @classmethod
    def of(cls, model: GripperModel, open_counts: int | None = None, closed_counts: int | None = None) -> Stroke:
        """A model's stroke with its nominal stops, or the ``open_counts`` / ``closed_counts`` measured on a unit."""
        return cls(
            model.open_counts if open_counts is None else open_counts,
            model.closed_counts if closed_counts is None else closed_counts,
            model.stroke_mm,
        )

    def __post_init__(self) -> None:
        if not 0 <= self.open_counts < self.closed_counts <= 255:
            raise ValueError(
                f"open_counts/closed_counts: 0 ≤ open < closed ≤ 255, got {self.open_counts}, {self.closed_counts}"
            )
        if not self.stroke_mm > 0:
            raise ValueError(f"stroke_mm: > 0 mm, got {self.stroke_mm}")

    def mm(self, counts: int) -> float:
        """The opening (mm) at a position in counts, clipped to [0, stroke]."""
        span = self.closed_counts - self.open_counts
        opening = self.stroke_mm * (self.closed_counts - counts) / span
        return min(self.stroke_mm, max(0.0, opening))

    def counts(self, opening_mm: float) -> int:
        """The position request (counts) for an opening (mm); ValueError outside [0, stroke]."""
        if not 0.0 <= opening_mm <= self.stroke_mm:
            raise ValueError(f"opening_mm: within [0, {self.stroke_mm:g}] mm, got {opening_mm}")
        span = self.closed_counts - self.open_counts
        return round(self.closed_counts - opening_mm * span / self.stroke_mm)


@dataclass(frozen=True)
class RobotiqStatus:
    """One reading of the gripper's registers: ``sta`` activation status, ``obj`` object status, ``pre`` the echoed
    position request, ``pos`` the position (counts), ``opening_mm`` the opening it maps to."""

    sta: int
    obj: int
    pre: int
    pos: int
    opening_mm: float


def _fraction(name: str, value: float) -> int:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name}: a fraction in [0, 1] of the gripper's range, got {value}")
    return round(255 * value)


class RobotiqGripper:
    """A :class:`~robot.hardware.Gripper` on the Robotiq URCap socket at ``host:port`` (the UR controller).

    ``model`` is the gripper behind it (the 2F-140 by default), ``stroke`` its counts ↔ mm calibration (the model's
    nominal one by default). ``timeout_s`` bounds every answer and every wait for the gripper to take a request;
    ``motion_timeout_s`` a motion; ``activation_timeout_s`` the activation; ``settle_s`` is the pause after the reset
    (the URCap's own is 0.5 s); ``poll_s`` the polling interval. Connects at once; :meth:`disconnect` closes the
    socket."""

    def __init__(
        self,
        host: str,
        port: int = URCAP_PORT,
        *,
        model: GripperModel = ROBOTIQ_2F_140,
        stroke: Stroke | None = None,
        timeout_s: float = 2.0,
        motion_timeout_s: float = 6.0,
        activation_timeout_s: float = 10.0,
        settle_s: float = 0.5,
        poll_s: float = 0.01,
    ) -> None:
        self.host, self.port = host, port
        self.model = model
        self.stroke = stroke or Stroke.of(model)
        if self.stroke.stroke_mm != model.stroke_mm:
            raise ValueError(f"stroke: {self.stroke.stroke_mm:g} mm, but a {model.name} opens {model.stroke_mm:g} mm")
        self.timeout_s, self.motion_timeout_s = timeout_s, motion_timeout_s
        self.activation_timeout_s, self.settle_s, self.poll_s = activation_timeout_s, settle_s, poll_s
        self._lock = threading.Lock()  # one command and its answer at a time
        self._sock = self._connect()

    @property
    def address(self) -> str:
        return f"robotiq://{self.host}:{self.port}"

    def _connect(self) -> socket.socket:
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
        except ConnectionRefusedError:
            raise BackendUnavailable(
                f"{self.address}: connection refused. Check that {self.host} is the UR controller, that the Robotiq "
                f"Grippers URCap is installed there and the gripper is set up in its Installation tab (the URCap "
                f"opens TCP {self.port} only then), and that the controller has booted"
            ) from None
        except OSError as exc:  # unreachable, timed out, no such host
            raise BackendUnavailable(
                f"{self.address}: cannot reach it ({exc}). Check the network cable and the controller's IP address "
                f"(Settings > System > Network on the teach pendant)"
            ) from None
        sock.settimeout(self.timeout_s)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return sock

    def disconnect(self) -> None:
        """Close the socket (the gripper keeps its state)."""
        self._sock.close()

    # --- the wire ---------------------------------------------------------------------------------------------------

    def _exchange(self, command: str, partial: Callable[[str], bool]) -> str:
        """Send one command line and read its answer: until a line end, or until what came cannot be the start of
        a longer answer (``partial`` says whether it still can)."""
        with self._lock:
            try:
                self._sock.sendall(command.encode("ascii") + b"\n")
                answer = b""
                while True:
                    chunk = self._sock.recv(_ANSWER_BYTES)
                    if not chunk:
                        came = f" (it had sent {answer.decode(errors='replace')!r})" if answer else ""
                        raise GripperLinkError(
                            f"{self.address}: the gripper closed the connection after {command!r}{came}"
                        )
                    answer += chunk
                    text = answer.decode("ascii", errors="replace").strip()
                    if b"\n" in answer or not partial(text) or len(answer) > _ANSWER_BYTES:
                        return text
            except TimeoutError:
                raise GripperLinkError(f"{self.address}: no answer to {command!r} in {self.timeout_s:g} s") from None
            except OSError as exc:
                raise GripperLinkError(f"{self.address}: {command!r} failed: {exc}") from None

    def _set(self, **registers: int) -> None:
        command = "SET " + " ".join(f"{name} {value}" for name, value in registers.items())
        answer = self._exchange(command, lambda text: text != "ack" and "ack".startswith(text))
        if answer != "ack":
            raise GripperError(f"{self.address}: sent {command!r}, expected 'ack', got {answer!r}")

    def _get(self, name: str) -> int:
        command = f"GET {name}"
        answer = self._exchange(command, lambda text: f"{name} ".startswith(text))
        match = re.fullmatch(rf"{name} (\d{{1,3}})", answer)
        if match is None or int(match.group(1)) > 255:
            raise GripperError(f"{self.address}: sent {command!r}, expected '{name} <0-255>', got {answer!r}")
        return int(match.group(1))

    def _poll(self, what: str, ready: Callable[[], bool], timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not ready():
            if time.monotonic() > deadline:
                raise GripperError(f"{self.address}: {what} within {timeout_s:g} s")
            time.sleep(self.poll_s)

    # --- the Gripper protocol ---------------------------------------------------------------------------------------

    def activate(self) -> None:
        """The URCap's reset-and-activate: clears faults; the fingers may move while it calibrates."""
        self._set(ACT=0)
        self._set(ATR=0)
        self._poll(
            "no reset (ACT and STA back to 0)", lambda: self._get("ACT") == 0 and self._get("STA") == 0, self.timeout_s
        )
        time.sleep(self.settle_s)
        self._set(ACT=1)
        last = {"STA": -1}

        def active() -> bool:
            last["STA"] = self._get("STA")
            return last["STA"] == STA_ACTIVE and self._get("ACT") == 1

        try:
            self._poll("not activated (STA 3)", active, self.activation_timeout_s)
        except GripperError as exc:
            raise GripperError(f"{exc}; the last GET STA answered {last['STA']}") from None
        log.info("%s: activated", self.address)

    def _move(self, counts: int, speed: float, force: float) -> int:
        """Go to a position request (counts) and wait until the fingers stop; the final ``OBJ``."""
        spe, fo = _fraction("speed", speed), _fraction("force", force)
        sta = self._get("STA")
        if sta != STA_ACTIVE:
            raise GripperError(f"{self.address}: not activated (GET STA answered {sta}): call activate() first")
        self._set(POS=counts, SPE=spe, FOR=fo, GTO=1)
        self._poll(
            f"no echo of the position request {counts} (GET PRE)", lambda: self._get("PRE") == counts, self.timeout_s
        )
        obj = {"OBJ": OBJ_MOVING}

        def stopped() -> bool:
            obj["OBJ"] = self._get("OBJ")
            return obj["OBJ"] != OBJ_MOVING

        self._poll(f"the fingers still moving toward {counts}", stopped, self.motion_timeout_s)
        return obj["OBJ"]

    def open(self, speed: float = 1.0, force: float = 0.5) -> None:
        if self._move(0, speed, force) == OBJ_OPENING_STOPPED:
            log.warning("%s: opening stopped on an object (OBJ 1)", self.address)

    def close(self, speed: float = 1.0, force: float = 0.5) -> bool:
        return self._move(255, speed, force) == OBJ_GRIPPED

    def move_to_mm(self, opening_mm: float, speed: float = 1.0, force: float = 0.5) -> int:
        """Go to an opening (mm, see :class:`Stroke`), e.g. a pre-grasp width; returns the final ``OBJ``."""
        return self._move(self.stroke.counts(opening_mm), speed, force)

    @property
    def object_detected(self) -> bool:
        return self._get("OBJ") == OBJ_GRIPPED

    @property
    def opening_mm(self) -> float:
        return self.stroke.mm(self._get("POS"))

    def status(self) -> RobotiqStatus:
        """The registers now (four round trips)."""
        pos = self._get("POS")
        return RobotiqStatus(self._get("STA"), self._get("OBJ"), self._get("PRE"), pos, self.stroke.mm(pos))
