"""A fake UR controller's RTDE server (port 30004 protocol, version 2), run as its own process by the tests:

    python -m tests.capture.fake_rtde HOST PORT [--pose X,Y,Z,RX,RY,RZ] [--q Q1,...,Q6] [--safety-status-bits N]
        [--analog-input0 V] [--analog-input1 V] [--digital-input-bits N]
        [--vacuum-analog OUT,IN,VOLTS] [--vacuum-switch OUT,BIT] [--log FILE]

It answers the handshake a client makes (request protocol version 'V', get controller version 'v', setup outputs
'O' with a type per requested variable, 'NOT_FOUND' for unknown ones, setup inputs 'I' with a recipe id of the
connection's own, counted from 1, and a type per input, 'IN_USE' for a register another connection holds, start 'S',
pause 'P') and then streams data packages 'U' of the output recipe at 125 Hz with the TCP pose (metres, rotation
vector), joints (rad), safety bits and the standard analog inputs (V) and digital input bits given on the command
line, until the client goes. It prints ``ready`` once listening.

The client's own data packages 'U' (an input recipe's id and its values, as ``RTDEIOInterface`` sends them) are
decoded by the recipe's types and applied as the controller applies them: ``standard_digital_output_mask`` /
``standard_digital_output`` set the masked standard digital outputs, which then show in
``actual_digital_output_bits``. With ``--log FILE`` each one is appended to FILE as a JSON line
``{"recipe": ID, "values": {NAME: VALUE}}``. ``--vacuum-analog OUT,IN,VOLTS`` plays a vacuum sensor behind a valve:
while standard digital output OUT is on, standard analog input IN reads VOLTS (the ``--analog-inputIN`` value
otherwise); ``--vacuum-switch OUT,BIT`` likewise sets digital input BIT while OUT is on.

Packets: big-endian, a uint16 size (header included) and a uint8 type, then the payload (Universal Robots' RTDE
guide).
"""

from __future__ import annotations

import argparse
import json
import re
import socket
import struct
import sys
import threading
import time
from pathlib import Path

CONTROLLER_VERSION = (3, 15, 7, 106331)  # a CB3 on PolyScope 3.15: ur_rtde then streams at 125 Hz
TYPES = {
    "timestamp": "DOUBLE",
    "actual_q": "VECTOR6D",
    "actual_qd": "VECTOR6D",
    "target_q": "VECTOR6D",
    "actual_TCP_pose": "VECTOR6D",
    "target_TCP_pose": "VECTOR6D",
    "actual_TCP_speed": "VECTOR6D",
    "robot_mode": "INT32",
    "safety_mode": "INT32",
    "runtime_state": "UINT32",
    "robot_status_bits": "UINT32",
    "safety_status_bits": "UINT32",
    "speed_scaling": "DOUBLE",
    "actual_digital_input_bits": "UINT64",
    "actual_digital_output_bits": "UINT64",
    "standard_analog_input0": "DOUBLE",
    "standard_analog_input1": "DOUBLE",
}
# what a client may write (input recipes); registers by pattern below
INPUT_TYPES = {
    "standard_digital_output_mask": "UINT8",
    "standard_digital_output": "UINT8",
    "configurable_digital_output_mask": "UINT8",
    "configurable_digital_output": "UINT8",
    "tool_digital_output_mask": "UINT8",
    "tool_digital_output": "UINT8",
    "speed_slider_mask": "UINT32",
    "speed_slider_fraction": "DOUBLE",
    "standard_analog_output_mask": "UINT8",
    "standard_analog_output_type": "UINT8",
    "standard_analog_output_0": "DOUBLE",
    "standard_analog_output_1": "DOUBLE",
}
REGISTER = re.compile(r"^input_(int|double|bit)_register_(\d+)$")
REGISTER_TYPES = {"int": "INT32", "double": "DOUBLE", "bit": "BOOL"}
FORMATS = {
    "DOUBLE": ">d",
    "VECTOR6D": ">6d",
    "INT32": ">i",
    "UINT32": ">I",
    "UINT64": ">Q",
    "UINT8": ">B",
    "BOOL": ">?",
}


def _packet(kind: bytes, payload: bytes = b"") -> bytes:
    return struct.pack(">HB", 3 + len(payload), kind[0]) + payload


def _receive(conn: socket.socket) -> tuple[bytes, bytes] | None:
    head = _exactly(conn, 3)
    if head is None:
        return None
    size, kind = struct.unpack(">HB", head)
    payload = _exactly(conn, size - 3) if size > 3 else b""
    return (bytes([kind]), payload) if payload is not None else None


def _exactly(conn: socket.socket, n: int) -> bytes | None:
    data = b""
    while len(data) < n:
        chunk = conn.recv(n - len(data))
        if not chunk:
            return None
        data += chunk
    return data


def input_type(name: str) -> str | None:
    """The RTDE type of an input recipe's field, None for a name the controller does not know."""
    if name in INPUT_TYPES:
        return INPUT_TYPES[name]
    match = REGISTER.match(name)
    if match and int(match.group(2)) < 48:
        return REGISTER_TYPES[match.group(1)]
    return None


def _decode(types: list[str], payload: bytes) -> list[object]:
    values: list[object] = []
    offset = 0
    for kind in types:
        fmt = FORMATS[kind]
        size = struct.calcsize(fmt)
        (value,) = struct.unpack_from(fmt, payload, offset)
        values.append(value)
        offset += size
    if offset != len(payload):
        raise ValueError(f"a data package of {len(payload)} bytes for a recipe of {offset}")
    return values


class Peer:
    def __init__(
        self,
        pose: list[float],
        q: list[float],
        safety_bits: int,
        analog: tuple[float, float] = (0.0, 0.0),
        digital_in: int = 0,
        vacuum_analog: tuple[int, int, float] | None = None,
        vacuum_switch: tuple[int, int] | None = None,
        log: Path | None = None,
    ) -> None:
        self.values: dict[str, object] = {
            "actual_TCP_pose": pose,
            "target_TCP_pose": pose,
            "actual_q": q,
            "target_q": q,
            "actual_qd": [0.0] * 6,
            "actual_TCP_speed": [0.0] * 6,
            "robot_mode": 7,  # running
            "safety_mode": 3 if safety_bits & 4 else 1,  # protective stop, else normal
            "runtime_state": 2,  # playing
            "robot_status_bits": 0b1011,
            "safety_status_bits": safety_bits,
            "speed_scaling": 1.0,
            "actual_digital_input_bits": digital_in,
            "actual_digital_output_bits": 0,
        }
        self.analog = analog
        self.digital_in = digital_in
        self.vacuum_analog = vacuum_analog
        self.vacuum_switch = vacuum_switch
        self.log = log
        self.start = time.monotonic()
        self.lock = threading.Lock()  # the outputs and the registers held, shared by every connection
        self.held: dict[str, int] = {}  # input register -> the connection holding it

    def _value(self, name: str) -> object:
        if name == "timestamp":
            return time.monotonic() - self.start
        outputs = int(self.values["actual_digital_output_bits"])  # type: ignore[call-overload]
        if name.startswith("standard_analog_input"):
            index = int(name[-1])
            if self.vacuum_analog is not None:
                out, inp, volts = self.vacuum_analog
                if inp == index and outputs >> out & 1:
                    return volts
            return self.analog[index]
        if name == "actual_digital_input_bits" and self.vacuum_switch is not None:
            out, bit = self.vacuum_switch
            return self.digital_in | (1 << bit) if outputs >> out & 1 else self.digital_in & ~(1 << bit)
        return self.values[name]

    def package(self, names: list[str]) -> bytes:
        out = b""
        with self.lock:
            for name in names:
                value = self._value(name)
                fmt = FORMATS[TYPES[name]]
                out += struct.pack(fmt, *value) if isinstance(value, list) else struct.pack(fmt, value)
        return out

    def _setup_inputs(self, names: list[str], conn_id: int) -> list[str]:
        types: list[str] = []
        with self.lock:
            for name in names:
                kind = input_type(name)
                if kind is None:
                    types.append("NOT_FOUND")
                elif REGISTER.match(name) and self.held.get(name, conn_id) != conn_id:
                    types.append("IN_USE")
                else:
                    types.append(kind)
            if all(t in FORMATS for t in types):
                for name in names:
                    if REGISTER.match(name):
                        self.held[name] = conn_id
        return types

    def _apply(self, recipe: int, names: list[str], values: list[object]) -> None:
        fields = dict(zip(names, values, strict=True))
        with self.lock:
            if "standard_digital_output_mask" in fields:
                mask = int(fields["standard_digital_output_mask"])  # type: ignore[call-overload]
                level = int(fields.get("standard_digital_output", 0))  # type: ignore[call-overload]
                bits = int(self.values["actual_digital_output_bits"])  # type: ignore[call-overload]
                self.values["actual_digital_output_bits"] = (bits & ~mask) | (level & mask)
            if "configurable_digital_output_mask" in fields:  # bits 8-15 of the outputs
                mask = int(fields["configurable_digital_output_mask"]) << 8  # type: ignore[call-overload]
                level = int(fields.get("configurable_digital_output", 0)) << 8  # type: ignore[call-overload]
                bits = int(self.values["actual_digital_output_bits"])  # type: ignore[call-overload]
                self.values["actual_digital_output_bits"] = (bits & ~mask) | (level & mask)
            if self.log is not None:
                with self.log.open("a") as out:
                    out.write(json.dumps({"recipe": recipe, "values": fields}) + "\n")

    def serve(self, conn: socket.socket) -> None:
        conn_id = id(conn)
        outputs: list[str] = []
        recipes: dict[int, tuple[list[str], list[str]]] = {}  # this connection's input recipes: names, types
        streaming = threading.Event()
        gone = threading.Event()
        lock = threading.Lock()

        def stream() -> None:
            while not gone.is_set():
                if streaming.is_set() and outputs:
                    try:
                        with lock:
                            conn.sendall(_packet(b"U", b"\x01" + self.package(outputs)))
                    except OSError:
                        return
                time.sleep(1 / 125)

        threading.Thread(target=stream, daemon=True).start()
        try:
            while (message := _receive(conn)) is not None:
                kind, payload = message
                if kind == b"V":
                    reply = _packet(b"V", b"\x01")
                elif kind == b"v":
                    reply = _packet(b"v", struct.pack(">IIII", *CONTROLLER_VERSION))
                elif kind == b"O":
                    # a double (the frequency), then the names, comma-separated (ur_rtde ends them with a comma)
                    names = [n for n in payload[8:].decode().split(",") if n]
                    known = all(n in TYPES for n in names)
                    types = ",".join(TYPES.get(n, "NOT_FOUND") for n in names)
                    outputs = names if known else []
                    reply = _packet(b"O", (b"\x01" if known else b"\x00") + types.encode())
                elif kind == b"I":
                    names = [n for n in payload.decode().split(",") if n]
                    in_types = self._setup_inputs(names, conn_id)
                    recipe = 0
                    if all(t in FORMATS for t in in_types):
                        recipe = len(recipes) + 1
                        recipes[recipe] = (names, in_types)
                    reply = _packet(b"I", bytes([recipe]) + ",".join(in_types).encode())
                elif kind == b"S":
                    reply = _packet(b"S", b"\x01")
                    streaming.set()
                elif kind == b"P":
                    streaming.clear()
                    reply = _packet(b"P", b"\x01")
                elif kind == b"U" and payload:
                    recipe = payload[0]
                    if recipe in recipes:
                        names, in_types = recipes[recipe]
                        try:
                            self._apply(recipe, names, _decode(in_types, payload[1:]))
                        except (ValueError, struct.error) as exc:
                            sys.stderr.write(f"recipe {recipe}: {exc}\n")
                    continue  # the controller answers no data package
                else:
                    continue
                with lock:
                    conn.sendall(reply)
        except OSError:
            pass
        finally:
            gone.set()
            with self.lock:
                for name in [n for n, holder in self.held.items() if holder == conn_id]:
                    del self.held[name]
            conn.close()


def _numbers(text: str, count: int) -> list[float]:
    values = [float(v) for v in text.split(",")]
    if len(values) != count:
        raise SystemExit(f"expected {count} numbers, got {text!r}")
    return values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("host")
    parser.add_argument("port", type=int)
    parser.add_argument("--pose", default="0,0,0,0,0,0")
    parser.add_argument("--q", default="0,0,0,0,0,0")
    parser.add_argument("--safety-status-bits", type=int, default=1)
    parser.add_argument("--analog-input0", type=float, default=0.0)
    parser.add_argument("--analog-input1", type=float, default=0.0)
    parser.add_argument("--digital-input-bits", type=int, default=0)
    parser.add_argument("--vacuum-analog", default=None, help="OUT,IN,VOLTS")
    parser.add_argument("--vacuum-switch", default=None, help="OUT,BIT")
    parser.add_argument("--log", type=Path, default=None)
    args = parser.parse_args()
    vacuum_analog = None
    if args.vacuum_analog:
        out, inp, volts = _numbers(args.vacuum_analog, 3)
        vacuum_analog = (int(out), int(inp), volts)
    vacuum_switch = None
    if args.vacuum_switch:
        out, bit = _numbers(args.vacuum_switch, 2)
        vacuum_switch = (int(out), int(bit))
    peer = Peer(
        _numbers(args.pose, 6),
        _numbers(args.q, 6),
        args.safety_status_bits,
        (args.analog_input0, args.analog_input1),
        args.digital_input_bits,
        vacuum_analog,
        vacuum_switch,
        args.log,
    )
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind((args.host, args.port))
    server.listen(4)
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    while True:
        conn, _ = server.accept()
        threading.Thread(target=peer.serve, args=(conn,), daemon=True).start()


if __name__ == "__main__":
    main()
