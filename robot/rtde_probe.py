"""A bounded check that an RTDE peer answers before ur-rtde is handed the host.

ur-rtde 1.6.5's interfaces block in their constructors, holding the GIL, until the controller answers the RTDE
handshake: a peer that accepts the TCP connection but never answers (a wrong device on port 30004, a controller
still booting, a firewall that accepts and drops) hangs the whole process with no way to time it out from Python.
So before a real interface is made, :func:`check_rtde` sends the handshake's first message itself on a socket with
a timeout: ``RTDE_REQUEST_PROTOCOL_VERSION`` (type ``'V'``, protocol 2; a package is a big-endian uint16 size that
counts the 3-byte header, a type byte, the payload) and expects the controller's ``'V'`` answer with ``accepted``
1. No answer in time, a closed connection or another answer is :class:`~robot.hardware.BackendUnavailable`.
"""

from __future__ import annotations

import socket
import struct
import time

from robot.hardware import BackendUnavailable

RTDE_PORT = 30004
PROTOCOL_VERSION = 2
_HEADER = struct.Struct(">HB")


def _read(sock: socket.socket, n: int, deadline: float) -> bytes:
    data = b""
    while len(data) < n:
        sock.settimeout(max(0.001, deadline - time.monotonic()))
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError("the peer closed the connection")
        data += chunk
    return data


def check_rtde(host: str, port: int = RTDE_PORT, timeout_s: float = 2.0) -> None:
    """Raise :class:`BackendUnavailable` unless ``host:port`` answers an RTDE protocol-version request within
    ``timeout_s`` (s, for the connection and the answer together)."""
    address = f"ur-rtde://{host}" + ("" if port == RTDE_PORT else f":{port}")
    deadline = time.monotonic() + timeout_s
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.sendall(_HEADER.pack(_HEADER.size + 2, ord("V")) + struct.pack(">H", PROTOCOL_VERSION))
            size, kind = _HEADER.unpack(_read(sock, _HEADER.size, deadline))
            # the answer is 4 bytes; anything else is not the controller (and its size may be any garbage)
            payload = _read(sock, size - _HEADER.size, deadline) if kind == ord("V") and size == 4 else b""
    except TimeoutError:
        raise BackendUnavailable(
            f"{address}: connected, but no RTDE answer in {timeout_s:g} s: is it a UR controller (port {port}), and "
            f"has it finished booting?"
        ) from None
    except OSError as exc:
        raise BackendUnavailable(f"{address}: cannot connect ({exc}): check the cable and the address") from None
    if kind != ord("V") or payload[:1] != b"\x01":
        raise BackendUnavailable(
            f"{address}: port {port} does not speak RTDE (answered type {kind}, {payload[:8]!r} to the protocol "
            f"version {PROTOCOL_VERSION} request)"
        )
