"""The inference form of EgoNeMo (egonemo.model.inference) computes what the eager model does."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import torch
from torch import nn

from egonemo.model.estimator import MoDEstimator
from egonemo.model.inference import (
    CompiledPillarEncoder,
    PatchConvTranspose,
    PointwiseConv,
    as_matmuls,
    fold_batchnorm,
    optimize_for_inference,
)
from egonemo.model.network import EgoNeMo
from egonemo.model.pillars import PillarEncoder, split_pillar_weights
from egonemo.model.presets import EgoNeMoConfig


def _trained_looking(model: nn.Module) -> nn.Module:
    """BatchNorm with non-trivial statistics and affine terms, in eval mode."""
    with torch.no_grad():
        for module in model.modules():
            if isinstance(module, nn.modules.batchnorm._BatchNorm):
                assert module.running_mean is not None and module.running_var is not None
                module.running_mean.uniform_(-0.3, 0.3)
                module.running_var.uniform_(0.3, 3.0)
                module.weight.uniform_(0.5, 1.5)
                module.bias.uniform_(-0.2, 0.2)
    return model.eval()


def _cloud(rng: np.random.Generator, n: int, columns: int = 4) -> torch.Tensor:
    """Points in and around a 10 m crop, with pillars of many points (the scan's clumps)."""
    xyz = rng.normal(0, 4, (n, 3)) * [1, 1, 0.5]
    xyz[: n // 4, :2] = rng.integers(-20, 20, (n // 4, 2)) * 0.25  # on cell boundaries
    cloud = np.concatenate([xyz, rng.uniform(0, 1, (n, 1))], axis=1)[:, :columns]
    return torch.as_tensor(cloud, dtype=torch.float32)


def test_folding_batchnorm_keeps_the_function() -> None:
    seq = nn.Sequential(
        nn.Conv2d(3, 5, 3, padding=1, bias=False),
        nn.BatchNorm2d(5, eps=1e-3),
        nn.ReLU(),
        nn.ConvTranspose2d(5, 4, 2, stride=2, bias=False),
        nn.BatchNorm2d(4, eps=1e-3),
        nn.Conv2d(4, 2, 1),  # no BatchNorm after it: left alone
    )
    model = _trained_looking(seq)
    x = torch.randn(2, 3, 6, 7)
    expected = model(x)
    assert fold_batchnorm(model) == 2
    assert [type(m).__name__ for m in model] == [
        "Conv2d",
        "Identity",
        "ReLU",
        "ConvTranspose2d",
        "Identity",
        "Conv2d",
    ]
    torch.testing.assert_close(model(x), expected, atol=1e-6, rtol=1e-5)


def test_folding_needs_eval_mode() -> None:
    with pytest.raises(ValueError, match="eval mode"):
        fold_batchnorm(nn.Sequential(nn.Conv2d(1, 1, 1), nn.BatchNorm2d(1)))


@pytest.mark.parametrize("columns", [3, 4], ids=["xyz", "xyzi"])
def test_compiled_pillars_equal_the_eager_encoder(
    make_config: Callable[..., EgoNeMoConfig], columns: int
) -> None:
    grid = make_config().model.grid
    eager = _trained_looking(PillarEncoder(grid, channels=12, z_range_m=(-1.0, 1.0)))
    assert isinstance(eager, PillarEncoder)
    compiled = CompiledPillarEncoder(eager)
    rng = np.random.default_rng(3)
    clouds = [_cloud(rng, 3000, columns), _cloud(rng, 40, columns)]
    clouds[0][:3] = torch.tensor([float("nan"), float("inf"), -float("inf")])[:, None]
    clouds[0][3:8] = clouds[0][8:13]  # duplicated points: the max is the same
    clouds[0][13, columns - 1] = float("nan")  # one non-finite column drops the point
    clouds[0][14, 2] = 1.0  # z at the range's open end: dropped
    with torch.no_grad():
        expected = eager(clouds)
        got = compiled(clouds)
    assert got.shape == expected.shape == (2, 12, grid.num_cells, grid.num_cells)
    torch.testing.assert_close(got, expected, atol=1e-5, rtol=1e-5)
    # Every occupied pillar of the eager canvas is occupied here too (same cells, same points).
    assert torch.equal(got.abs().sum(1) > 0, expected.abs().sum(1) > 0)
    # An empty cloud gives an empty canvas, as the eager encoder does.
    with torch.no_grad():
        assert torch.count_nonzero(compiled([torch.zeros(0, 4)])) == 0


def test_compiled_pillars_fall_back_to_eager_with_gradients(
    make_config: Callable[..., EgoNeMoConfig],
) -> None:
    grid = make_config().model.grid
    compiled = CompiledPillarEncoder(_trained_looking(PillarEncoder(grid, channels=4)))  # type: ignore[arg-type]
    cloud = _cloud(np.random.default_rng(0), 200).requires_grad_()
    out = compiled([cloud])
    out.sum().backward()
    assert cloud.grad is not None and cloud.grad.abs().sum() > 0


@pytest.mark.parametrize("input_kind", ["points", "occupancy"])
def test_optimized_model_equals_the_eager_model(
    make_config: Callable[..., EgoNeMoConfig], input_kind: str
) -> None:
    model = _trained_looking(EgoNeMo(make_config("motion-gs-freq-pni", input_kind).model))
    assert isinstance(model, EgoNeMo)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    fast = optimize_for_inference(model)
    rng = np.random.default_rng(1)
    clouds = [_cloud(rng, 2500), _cloud(rng, 900)]
    xy = torch.as_tensor(rng.uniform(-6, 6, (2, 50, 2)), dtype=torch.float32)
    with torch.no_grad():
        bev, bev_fast = model.encode(clouds), fast.encode(clouds)
        torch.testing.assert_close(bev_fast, bev, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(fast.frequency(bev), model.frequency(bev), atol=1e-5, rtol=0)
        mix, mix_fast = model.motion(bev, xy), fast.motion(bev_fast, xy)
    torch.testing.assert_close(mix_fast.log_weights, mix.log_weights, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(mix_fast.mean_speed, mix.mean_speed, atol=1e-5, rtol=1e-5)
    # The original is untouched: same weights, its BatchNorms still there.
    for key, value in model.state_dict().items():
        assert torch.equal(value, before[key]), key
    assert any(isinstance(m, nn.BatchNorm2d) for m in model.backbone.modules())
    assert not any(isinstance(m, nn.BatchNorm2d) for m in fast.backbone.modules())
    assert any(isinstance(m, PatchConvTranspose) for m in fast.backbone.modules())


def test_estimator_estimates_with_the_inference_form(
    make_config: Callable[..., EgoNeMoConfig],
) -> None:
    cfg = make_config()
    model = _trained_looking(EgoNeMo(cfg.model))
    assert isinstance(model, EgoNeMo)
    fast = MoDEstimator.from_model(model, cfg, "cpu")
    eager = MoDEstimator.from_model(model, cfg, "cpu", optimize=False)
    assert eager.inference_model is eager.model and fast.inference_model is not fast.model
    assert isinstance(fast.inference_model.pillars, CompiledPillarEncoder)
    rng = np.random.default_rng(2)
    points = _cloud(rng, 3000).numpy()
    xy = rng.uniform(-5, 5, (40, 2))
    speed, heading = rng.uniform(0, 2, 40), rng.uniform(0, 2 * np.pi, 40)
    np.testing.assert_allclose(
        fast.estimate(points).log_prob(xy, speed, heading),
        eager.estimate(points).log_prob(xy, speed, heading),
        atol=1e-4,
        rtol=1e-5,
    )


def test_split_pillar_weights_is_the_linear_layer_on_the_nine_features() -> None:
    # One pillar of three points, its features built by hand as PointPillars decorates them.
    rng = np.random.default_rng(4)
    w = torch.as_tensor(rng.normal(size=(9, 5)))  # (9, C)
    centre = np.array([1.3, -0.7])
    pts = np.column_stack([centre + rng.uniform(-0.1, 0.1, (3, 2)), rng.normal(size=(3, 2))])
    mean = pts[:, :3].mean(0)
    feats = np.column_stack([pts, pts[:, :3] - mean, pts[:, :2] - centre])  # (3, 9)
    expected = feats @ w.numpy()  # (3, C)
    point, pillar = split_pillar_weights(w)
    local = np.column_stack([pts[:, :2] - centre, pts[:, 2:]])  # dx, dy, z, i
    constant = np.r_[centre, mean[:2] - centre, mean[2]] @ pillar.numpy()
    np.testing.assert_allclose(local @ point.numpy() + constant, expected, rtol=1e-12, atol=1e-12)


def test_one_by_one_and_patch_convs_become_matmuls() -> None:
    seq = nn.Sequential(
        nn.Conv2d(3, 6, 1),  # → PointwiseConv
        nn.ConvTranspose2d(6, 5, 1, bias=False),  # kernel = stride = 1 → PatchConvTranspose
        nn.ConvTranspose2d(5, 4, 2, stride=2),  # → PatchConvTranspose
        nn.ConvTranspose2d(4, 4, 4, stride=4, bias=False),  # → PatchConvTranspose
        nn.Conv2d(4, 3, 3, padding=1),  # a 3×3 conv: left alone
        nn.ConvTranspose2d(3, 2, 3, stride=2),  # kernel ≠ stride: left alone
        nn.Conv2d(2, 2, 1, stride=2),  # strided 1×1: left alone
    ).eval()
    x = torch.randn(2, 3, 5, 7)
    with torch.no_grad():
        expected = seq(x)
        assert as_matmuls(seq) == 4
        kinds = [type(m).__name__ for m in seq]
        matmuls = [
            "PointwiseConv",
            "PatchConvTranspose",
            "PatchConvTranspose",
            "PatchConvTranspose",
        ]
        assert kinds == [*matmuls, "Conv2d", "ConvTranspose2d", "Conv2d"]
        head = nn.Sequential(*list(seq)[:4])
        out = head(x.to(memory_format=torch.channels_last))
        assert out.shape == (2, 4, 40, 56) and out.is_contiguous(memory_format=torch.channels_last)
        torch.testing.assert_close(seq(x), expected, atol=1e-5, rtol=1e-5)  # NCHW input too
        torch.testing.assert_close(
            seq(x.to(memory_format=torch.channels_last)), expected, atol=1e-5, rtol=1e-5
        )


def test_matmul_forms_refuse_other_convs() -> None:
    with pytest.raises(ValueError, match="1×1"):
        PointwiseConv(nn.Conv2d(2, 2, 3))
    with pytest.raises(ValueError, match="kernel = stride"):
        PatchConvTranspose(nn.ConvTranspose2d(2, 2, 2, stride=2, padding=1))
