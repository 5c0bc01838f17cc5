"""Checkpoints: saved and reloaded nets predict identically; corrupt or mismatched files are refused clearly."""

from __future__ import annotations

import dataclasses
import io

import numpy as np
import pytest
import torch

from labeling.prelabel.checkpoints import CheckpointError, from_bytes, to_bytes
from labeling.prelabel.nets import BrandModel, NetConfig, UNet, build
from labeling.prelabel.objects import logits


def _net(base: int = 4) -> UNet:
    torch.manual_seed(0)
    net = build(NetConfig("object", 4, 1, base=base, levels=3, uses_depth=True))
    assert isinstance(net, UNet)
    net.eval()
    return net


def test_a_factored_brand_model_reloads_with_both_nets_and_predicts_identically() -> None:
    torch.manual_seed(0)
    config = NetConfig("brandname", 1, 1, base=4, levels=2, scale=0.5, classes=("a", "b", "c"), classifier_base=4)
    model = build(config)
    assert isinstance(model, BrandModel)
    model.eval()
    again = from_bytes(to_bytes(model), expect_kind="brandname")
    assert isinstance(again, BrandModel) and again.config == config
    x, patches = torch.randn(2, 1, 40, 56), torch.randn(5, 3, 32, 96)
    with torch.no_grad():
        assert torch.equal(again(x), model(x)) and again(x).shape == (2, 1, 40, 56)
        assert torch.equal(again.classifier(patches), model.classifier(patches))
        assert model.classifier(patches).shape == (5, 3)
    plain = NetConfig("brandname", 1, 4, base=4, levels=2, classes=("a", "b", "c"))
    first_design = dataclasses.replace(config, classifier_base=0)  # the same segmenter, without a classifier
    out = io.BytesIO()
    torch.save(
        {
            "format": "textpnp-prelabel",
            "version": 1,
            "config": first_design.to_dict(),
            "state_dict": model.state_dict(),
        },
        out,
    )
    with pytest.raises(CheckpointError, match="weights do not match"):
        from_bytes(out.getvalue())
    with pytest.raises(ValueError, match="classifier_base"):
        build(NetConfig("object", 3, 1, classifier_base=4))
    with pytest.raises(ValueError, match="classifier_base"):
        build(dataclasses.replace(plain, classifier_base=4))  # four maps: not the factored model's one


def test_any_input_size_gives_logits_of_that_size() -> None:
    net = _net()
    out = net(torch.zeros(2, 4, 37, 53))
    assert out.shape == (2, 1, 37, 53)


def test_reloaded_checkpoint_predicts_identically() -> None:
    net = _net()
    inputs = [np.random.default_rng(1).normal(size=(4, 48, 64)).astype(np.float32) for _ in range(3)]
    before = logits(net, inputs)
    again = from_bytes(to_bytes(net), expect_kind="object")
    assert isinstance(again, UNet) and again.config == net.config
    np.testing.assert_array_equal(logits(again, inputs), before)
    assert np.abs(before).max() > 0  # a real output, not all zeros


def test_corrupt_checkpoint_is_refused() -> None:
    blob = to_bytes(_net())
    with pytest.raises(CheckpointError, match="not a readable torch checkpoint"):
        from_bytes(blob[: len(blob) // 2])
    with pytest.raises(CheckpointError, match="not a readable torch checkpoint"):
        from_bytes(b"definitely not a checkpoint")


def test_foreign_or_mismatched_checkpoints_are_refused() -> None:
    net = _net()
    plain = io.BytesIO()
    torch.save({"state_dict": net.state_dict()}, plain)
    with pytest.raises(CheckpointError, match="no format marker"):
        from_bytes(plain.getvalue())
    wider = io.BytesIO()
    config = {**net.config.to_dict(), "base": 8}
    torch.save({"format": "textpnp-prelabel", "version": 1, "config": config, "state_dict": net.state_dict()}, wider)
    with pytest.raises(CheckpointError, match="weights do not match its architecture"):
        from_bytes(wider.getvalue())
    with pytest.raises(CheckpointError, match="holds a object model, expected brandname"):
        from_bytes(to_bytes(net), expect_kind="brandname")
    future = io.BytesIO()
    torch.save({"format": "textpnp-prelabel", "version": 99, "config": config, "state_dict": {}}, future)
    with pytest.raises(CheckpointError, match="version 99 is not supported"):
        from_bytes(future.getvalue())
