"""bfloat16 autocast of the convolutional parts: the same model, nearly the same outputs."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from egonemo.model.network import EgoNeMo
from egonemo.model.presets import preset


def test_bfloat16_encoder_is_close_to_float32_and_trains() -> None:
    torch.manual_seed(0)
    cfg = preset("motion-gs-freq-pni").model
    small = dataclasses.replace(
        cfg,
        backbone=dataclasses.replace(cfg.backbone, block_channels=(8, 8, 8), up_channels=8),
    )
    fp32 = EgoNeMo(small).eval()
    bf16 = EgoNeMo(dataclasses.replace(small, precision="bfloat16")).eval()
    bf16.load_state_dict(fp32.state_dict())
    gen = torch.Generator().manual_seed(1)
    scale, shift = torch.tensor([20.0, 20.0, 2.5, 1.0]), torch.tensor([-10.0, -10.0, -0.7, 0.0])
    clouds = [torch.rand(3000, 4, generator=gen) * scale + shift]
    with torch.no_grad():
        a, b = fp32.encode(clouds), bf16.encode(clouds)
        qa, qb = fp32.frequency_logits(a), bf16.frequency_logits(b)
    assert b.dtype == torch.float32 and qb.dtype == torch.float32  # heads see float32
    # bfloat16 keeps 8 mantissa bits: relative errors of a few parts in a thousand per op.
    assert float(a.norm()) > 0  # the points lie in the z range: features are not all zero
    assert float((a - b).norm() / a.norm()) < 0.05
    assert float((qa - qb).norm() / qa.norm()) < 0.05
    bf16.train()
    mix = bf16.motion(bf16.encode(clouds), torch.zeros(1, 4, 2))
    loss = -mix.log_prob(torch.ones(1, 4), torch.zeros(1, 4)).mean()
    loss.backward()  # type: ignore[no-untyped-call]
    grads = [p.grad for p in bf16.backbone.parameters() if p.grad is not None]
    assert grads and all(bool(g.isfinite().all()) for g in grads)


def test_auto_precision_takes_bfloat16_only_where_the_device_has_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """On an AVX2-only CPU bfloat16 is emulated and ~7× slower than float32: auto avoids it."""
    from egonemo.model import network

    model = EgoNeMo(dataclasses.replace(preset("motion").model, precision="auto"))
    cpu = torch.device("cpu")
    for native in (True, False):
        monkeypatch.setattr(network, "native_bfloat16", lambda _type, n=native: n)
        with model.autocast(cpu):
            assert torch.is_autocast_enabled("cpu") is native
    with EgoNeMo(preset("motion").model).autocast(cpu):  # float32, the paper's default
        assert not torch.is_autocast_enabled("cpu")
    assert isinstance(network.native_bfloat16("cpu"), bool)
    assert network.native_bfloat16("meta") is False
