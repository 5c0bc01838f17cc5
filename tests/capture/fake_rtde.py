"""A fake UR controller's RTDE server (port 30004 protocol, version 2), run as its own process by the tests:

    python -m tests.capture.fake_rtde HOST PORT --pose X,Y,Z,RX,RY,RZ --q Q1,...,Q6 [--safety-status-bits N]

It answers the handshake a client makes (request protocol version 'V', get controller version 'v', setup outputs
'O' with a type per requested variable, 'NOT_FOUND' for unknown ones, setup inputs 'I', start 'S', pause 'P') and
then streams data packages 'U' of the output recipe at 125 Hz with the TCP pose (metres, rotation vector), joints
(rad) and safety bits given on the command line, until the client goes. It prints ``ready`` once listening.
Packets: big-endian, a uint16 size (header included) and a uint8 type, then the payload (Universal Robots' RTDE
guide).
"""

from __future__ import annotations

import argparse
import socket
import struct
import sys
import threading
import time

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
}
FORMATS = {"DOUBLE": ">d", "VECTOR6D": ">6d", "INT32": ">i", "UINT32": ">I", "UINT64": ">Q", "UINT8": ">B"}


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


class Peer:
    def __init__(self, pose: list[float], q: list[float], safety_bits: int) -> None:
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
            "actual_digital_input_bits": 0,
            "actual_digital_output_bits": 0,
        }
        self.start = time.monotonic()

    def package(self, names: list[str]) -> bytes:
        out = b""
        for name in names:
            value = time.monotonic() - self.start if name == "timestamp" else self.values[name]
            fmt = FORMATS[TYPES[name]]
            out += struct.pack(fmt, *value) if isinstance(value, list) else struct.pack(fmt, value)
        return out

    def serve(self, conn: socket.socket) -> None:
        outputs: list[str] = []
        streaming = threading.Event()
        gone = threading.Event()
        lock = threading.Lock()

        def stream() -> None:
            while not gone.is_set():
                if streaming.is_set():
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
                    reply = _packet(b"I", b"\x01" + ",".join("IN_USE" for _ in names).encode())
                elif kind == b"S":
                    reply = _packet(b"S", b"\x01")
                    streaming.set()
                elif kind == b"P":
                    streaming.clear()
                    reply = _packet(b"P", b"\x01")
                else:
                    continue  # data packages from the client (input recipes): nothing to do with them
                with lock:
                    conn.sendall(reply)
        except OSError:
            pass
        finally:
            gone.set()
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
    parser.add_argument("--pose", required=True)
    parser.add_argument("--q", required=True)
    parser.add_argument("--safety-status-bits", type=int, default=1)
    args = parser.parse_args()
    peer = Peer(_numbers(args.pose, 6), _numbers(args.q, 6), args.safety_status_bits)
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
