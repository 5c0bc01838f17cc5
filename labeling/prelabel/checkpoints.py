"""Saving and loading pre-labeller checkpoints; the one loading path for trained and user-supplied weights.

A checkpoint is a ``torch.save`` dict ``{format, version, config, state_dict}`` read back with
``weights_only=True`` (no pickled code runs). Anything else, or weights that do not fit the architecture the
config describes, is refused with a :class:`CheckpointError` saying what is wrong.
"""

from __future__ import annotations

import io
from typing import Any

import torch

from labeling.prelabel.nets import Net, NetConfig, build

FORMAT = "textpnp-prelabel"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be used; the message names the problem."""


def to_bytes(net: Net) -> bytes:
    out = io.BytesIO()
    torch.save(
        {"format": FORMAT, "version": VERSION, "config": net.config.to_dict(), "state_dict": net.state_dict()}, out
    )
    return out.getvalue()


def _config(data: dict[str, Any]) -> NetConfig:
    raw = data.get("config")
    if not isinstance(raw, dict):
        raise CheckpointError("checkpoint: has no config (architecture) dict")
    try:
        return NetConfig.from_dict(raw)
    except TypeError as exc:
        raise CheckpointError(f"checkpoint: config is not a pre-labeller architecture ({exc})") from None


def from_bytes(blob: bytes, expect_kind: str | None = None) -> Net:
    """The net stored in ``blob``, in eval mode; ``expect_kind`` refuses a net of the other kind."""
    try:
        data = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise CheckpointError(f"checkpoint: not a readable torch checkpoint ({exc.__class__.__name__})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint: not a {FORMAT} checkpoint (no format marker)")
    if data.get("version") != VERSION:
        raise CheckpointError(f"checkpoint: version {data.get('version')!r} is not supported (expected {VERSION})")
    config = _config(data)
    if expect_kind is not None and config.kind != expect_kind:
        raise CheckpointError(f"checkpoint: holds a {config.kind} model, expected {expect_kind}")
    try:
        net = build(config)
    except ValueError as exc:
        raise CheckpointError(f"checkpoint: {exc}") from None
    state = data.get("state_dict")
    if not isinstance(state, dict):
        raise CheckpointError("checkpoint: has no state_dict")
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).splitlines()[1].strip() if "\n" in str(exc) else str(exc)
        raise CheckpointError(f"checkpoint: weights do not match its architecture: {first}") from None
    net.eval()
    return net
