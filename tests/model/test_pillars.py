from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
import pytest
import torch

from egonemo.model.bev import BEVGrid
from egonemo.model.pillar_kernels import pillar_cells, pillar_sums
from egonemo.model.pillars import (
    FlatPoints,
    PillarEncoder,
    decorate,
    feature_moments,
    pillar_max,
)

GRID = BEVGrid()


def test_decoration_by_hand() -> None:
    points = torch.tensor(
        [
            [0.05, 0.05, 1.0, 0.5],  # pillar (ix 50, iy 50), centre (0.1, 0.1)
            [0.15, 0.10, 2.0, 0.2],  # same pillar; the pillar mean is (0.1, 0.075, 1.5)
            [-9.95, 9.90, 0.0, 1.0],  # pillar (ix 0, iy 99), centre (-9.9, 9.9), alone
        ]
    )
    flat = FlatPoints([points], GRID, (-3.0, 5.0))
    assert flat.ix.tolist() == [50, 50, 0]
    assert flat.iy.tolist() == [50, 50, 99]
    assert flat.pillar.tolist() == [50 * 100 + 50, 50 * 100 + 50, 99 * 100]
    expected = torch.tensor(
        [
            [0.05, 0.05, 1.0, 0.5, -0.05, -0.025, -0.5, -0.05, -0.05],
            [0.15, 0.10, 2.0, 0.2, 0.05, 0.025, 0.5, 0.05, 0.0],
            [-9.95, 9.90, 0.0, 1.0, 0.0, 0.0, 0.0, -0.05, 0.0],
        ]
    )
    feats = decorate(flat, GRID)
    torch.testing.assert_close(feats, expected, rtol=0, atol=1e-5)
    # The raw xyz are untouched (the in-place f_center bug of older implementations).
    torch.testing.assert_close(flat.points, points)


def test_crop_edges_and_z_range() -> None:
    points = torch.tensor(
        [
            [-10.0, 0.0, 0.0, 0.0],  # kept: the crop is [-10, 10)
            [9.9999, 0.0, 0.0, 0.0],  # kept
            [10.0, 0.0, 0.0, 0.0],  # dropped
            [0.0, -10.01, 0.0, 0.0],  # dropped
            [0.0, 0.0, 5.0, 0.0],  # dropped: z range is [-3, 5)
            [0.0, 0.0, float("nan"), 0.0],  # dropped: not finite
        ]
    )
    flat = FlatPoints([points], GRID, (-3.0, 5.0))
    assert flat.points.shape[0] == 2
    assert flat.ix.tolist() == [0, 99]


def _brute_force(encoder: PillarEncoder, clouds: list[torch.Tensor]) -> torch.Tensor:
    """The pseudo-image by Python loops over pillars (eval-mode BN written out)."""
    c = encoder.channels
    out = torch.zeros(len(clouds), c, 100, 100, dtype=torch.float64)
    w = encoder.linear.weight.double()
    bn = encoder.norm
    assert bn.running_mean is not None and bn.running_var is not None
    for b, cloud in enumerate(clouds):
        pillars: dict[tuple[int, int], list[list[float]]] = defaultdict(list)
        for x, y, z, i in cloud.tolist():
            ix, iy = math.floor((x + 10) / 0.2), math.floor((y + 10) / 0.2)
            if 0 <= ix < 100 and 0 <= iy < 100 and -3 <= z < 5:
                pillars[(ix, iy)].append([x, y, z, i])
        for (ix, iy), pts in pillars.items():
            mx = sum(p[0] for p in pts) / len(pts)
            my = sum(p[1] for p in pts) / len(pts)
            mz = sum(p[2] for p in pts) / len(pts)
            cx, cy = -10 + (ix + 0.5) * 0.2, -10 + (iy + 0.5) * 0.2
            feats = torch.tensor(
                [[x, y, z, i, x - mx, y - my, z - mz, x - cx, y - cy] for x, y, z, i in pts],
                dtype=torch.float64,
            )
            h = feats @ w.T
            h = (h - bn.running_mean.double()) / torch.sqrt(bn.running_var.double() + bn.eps)
            h = torch.relu(h * bn.weight.double() + bn.bias.double())
            out[b, :, iy, ix] = h.max(0).values
    return out


def test_scatter_matches_brute_force() -> None:
    gen = torch.Generator().manual_seed(3)
    encoder = PillarEncoder(GRID, channels=6).eval()
    with torch.no_grad():  # non-trivial BN statistics and affine
        encoder.norm.running_mean.normal_(generator=gen)  # type: ignore[union-attr]
        encoder.norm.running_var.uniform_(0.5, 2.0, generator=gen)  # type: ignore[union-attr]
        encoder.norm.weight.normal_(generator=gen)
        encoder.norm.bias.normal_(generator=gen)
    # Points packed into a 1 m square (many per pillar) plus a few spread over the crop.
    clouds = [
        torch.cat(
            [
                torch.rand(150, 4, generator=gen) * torch.tensor([1.0, 1.0, 2.0, 1.0]),
                (torch.rand(30, 4, generator=gen) * 2 - 1) * torch.tensor([11.0, 11.0, 4, 1]),
            ]
        )
        for _ in range(2)
    ]
    with torch.no_grad():
        ours = encoder(clouds)
    assert ours.shape == (2, 6, 100, 100)
    torch.testing.assert_close(ours.double(), _brute_force(encoder, clouds), rtol=0, atol=1e-5)


def test_empty_and_one_point_clouds_in_training_mode() -> None:
    encoder = PillarEncoder(GRID, channels=4).train()
    one = torch.tensor([[1.0, 2.0, 0.0, 0.3]])
    empty = torch.zeros(0, 4)
    # B is 3 even though the last cloud has no points (batch size is never inferred).
    out = encoder([one, torch.tensor([[0.0, 0.0, 0.0]]), empty])
    assert out.shape == (3, 4, 100, 100)
    assert torch.isfinite(out).all()
    assert (out[2] == 0).all()
    assert (out[0].sum(0) != 0).sum() <= 1  # one pillar at most is non-zero
    out = encoder([empty])  # only an empty cloud
    assert (out == 0).all()
    out.sum().backward()  # type: ignore[no-untyped-call]


def test_batchnorm_sees_real_points_only() -> None:
    encoder = PillarEncoder(GRID, channels=3, bn_momentum=1.0).train()
    gen = torch.Generator().manual_seed(4)
    cloud = torch.rand(7, 4, generator=gen)
    encoder([cloud])
    # With momentum 1 the running mean is the batch mean of the 7 real points' Linear outputs,
    # not diluted by the 10⁴ − few empty pillars.
    flat = FlatPoints([cloud], GRID, (-3.0, 5.0))
    expected = (decorate(flat, GRID) @ encoder.linear.weight.T).mean(0)
    torch.testing.assert_close(encoder.norm.running_mean, expected.detach())


def test_three_column_points_get_zero_intensity() -> None:
    encoder = PillarEncoder(GRID, channels=4).eval()
    xyz = torch.tensor([[1.0, 1.0, 0.5], [3.0, -2.0, 0.1]])
    with torch.no_grad():
        a = encoder([xyz])
        b = encoder([torch.cat([xyz, torch.zeros(2, 1)], 1)])
    torch.testing.assert_close(a, b)


@pytest.mark.parametrize("shape", [(5,), (5, 2), (5, 5)])
def test_bad_cloud_shapes_are_named(shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match="cloud 0 must be"):
        PillarEncoder(GRID)([torch.zeros(shape)])


def _layer_sequence(encoder: PillarEncoder, clouds: list[torch.Tensor]) -> torch.Tensor:
    """The encoder as plain layers: Linear → BatchNorm1d → ReLU → scatter amax (torch's)."""
    flat = FlatPoints(clouds, GRID, encoder.z_range_m)
    h = torch.relu(encoder.norm(encoder.linear(decorate(flat, GRID))))
    c = encoder.channels
    canvas = h.new_zeros(flat.num_pillars, c).scatter_reduce(
        0, flat.pillar[:, None].expand(-1, c), h, "amax", include_self=False
    )
    return canvas.view(len(clouds), 100, 100, c).permute(0, 3, 1, 2)


def _twin_encoders(
    gen: torch.Generator, channels: int, training: bool
) -> tuple[PillarEncoder, PillarEncoder]:
    """Two encoders with the same non-trivial BatchNorm (negative scales too), in ``training``."""
    first = PillarEncoder(GRID, channels=channels, bn_momentum=0.3)
    with torch.no_grad():
        first.norm.weight.normal_(generator=gen)
        first.norm.bias.normal_(generator=gen)
        first.norm.running_mean.normal_(generator=gen)  # type: ignore[union-attr]
        first.norm.running_var.uniform_(0.5, 2.0, generator=gen)  # type: ignore[union-attr]
    second = PillarEncoder(GRID, channels=channels, bn_momentum=0.3)
    second.load_state_dict(first.state_dict())
    return first.train(training), second.train(training)


def _assert_same_gradients_and_buffers(
    a: PillarEncoder, b: PillarEncoder, out_a: torch.Tensor, out_b: torch.Tensor, w: torch.Tensor
) -> None:
    """Backpropagate ``(out · w).sum()`` through both; every parameter's gradient and every
    buffer (the running statistics) agree."""
    (out_a * w).sum().backward()  # type: ignore[no-untyped-call]
    (out_b * w).sum().backward()  # type: ignore[no-untyped-call]
    for (name, p), q in zip(a.named_parameters(), b.parameters(), strict=True):
        assert p.grad is not None and q.grad is not None
        torch.testing.assert_close(p.grad, q.grad, rtol=1e-4, atol=1e-4, msg=name)
    for name, buffer in a.named_buffers():
        torch.testing.assert_close(buffer, dict(b.named_buffers())[name], msg=name)


@pytest.mark.parametrize("training", [True, False])
def test_folded_batchnorm_equals_the_layer_sequence(training: bool) -> None:
    # The folded BatchNorm and the max's own backward give the layers' values, the same
    # gradients of every parameter and the same running statistics (train) as torch's
    # BatchNorm1d + ReLU + scatter_reduce("amax").
    gen = torch.Generator().manual_seed(8)
    ours, reference = _twin_encoders(gen, 5, training)
    clouds = [
        torch.cat(
            [
                torch.rand(400, 4, generator=gen) * torch.tensor([2.0, 2.0, 2.0, 1.0]),
                (torch.rand(200, 4, generator=gen) * 2 - 1) * torch.tensor([10.0, 10.0, 2, 1]),
            ]
        )
        for _ in range(3)
    ]
    weights = torch.randn(3, 5, 100, 100, generator=gen)
    out, expected = ours(clouds), _layer_sequence(reference, clouds)
    torch.testing.assert_close(out, expected, rtol=1e-5, atol=1e-5)
    _assert_same_gradients_and_buffers(ours, reference, out, expected, weights)
    assert out.is_contiguous(memory_format=torch.channels_last)


def test_pillar_max_gradient_goes_to_the_max_point() -> None:
    # Pillar 0 holds points 0, 1, 3 (max at 1 in channel 0, at 3 in channel 1); pillar 2
    # holds point 2; pillar 1 is empty and reads 0.
    values = torch.tensor([[1.0, 5.0], [4.0, -2.0], [-3.0, -1.0], [2.0, 6.0]], requires_grad=True)
    out = pillar_max(values, torch.tensor([0, 0, 2, 0]), 3)
    torch.testing.assert_close(out, torch.tensor([[4.0, 6.0], [0.0, 0.0], [-3.0, -1.0]]))
    out.backward(torch.tensor([[10.0, 20.0], [30.0, 40.0], [50.0, 60.0]]))  # type: ignore[no-untyped-call]
    assert values.grad is not None
    torch.testing.assert_close(
        values.grad, torch.tensor([[0.0, 0.0], [10.0, 0.0], [50.0, 60.0], [0.0, 20.0]])
    )


def _clouds(
    gen: torch.Generator, sizes: tuple[int, ...] = (400, 250, 1), duplicates: bool = True
) -> list[torch.Tensor]:
    """Clumped points (many per pillar), spread ones (some outside the crop), duplicates."""
    clouds = []
    for n in sizes:
        clump = torch.rand(n, 4, generator=gen) * torch.tensor([1.5, 1.5, 2.0, 1.0])
        spread = (torch.rand(n, 4, generator=gen) * 2 - 1) * torch.tensor([11.0, 11.0, 4.0, 1.0])
        cloud = torch.cat([clump, spread])
        if duplicates:
            cloud[: n // 10] = cloud[n // 10 : 2 * (n // 10)]
        clouds.append(cloud)
    return clouds


def test_feature_moments_equal_the_decorated_features() -> None:
    clouds = _clouds(torch.Generator().manual_seed(11))
    flat = FlatPoints(clouds, GRID, (-3.0, 5.0))
    feats = decorate(flat, GRID).double()  # (N, 9)
    expected_mean = feats.mean(0)
    expected_cov = (feats - expected_mean).T @ (feats - expected_mean) / len(feats)
    # The same moments from the compiled sums (the compiled encoder's own inputs).
    points = torch.cat(clouds).numpy()
    starts = np.cumsum([0] + [len(c) for c in clouds])
    pillar = np.empty(len(points), np.int32)
    local = np.empty((len(points), 4), np.float32)
    f32 = np.float32
    pillar_cells(points, starts, 100, f32(10), f32(0.2), f32(-3), f32(5), pillar, local)
    assert np.array_equal(np.sort(pillar[pillar >= 0]), np.sort(flat.pillar.numpy()))
    count, total, local_sum, gram = pillar_sums(points, pillar, local, len(clouds) * 100 * 100)
    ids = np.flatnonzero(count)
    centre = -10 + (np.stack([ids % 100, (ids // 100) % 100], 1) + 0.5) * 0.2
    mean = total[ids] / count[ids, None]
    mean_f, cov_f = feature_moments(
        count[ids], centre, mean, local_sum[ids], local_sum.sum(0), gram
    )
    np.testing.assert_allclose(mean_f, expected_mean.numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(cov_f, expected_cov.numpy(), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("training", [True, False])
def test_compiled_path_equals_the_torch_ops(training: bool) -> None:
    # The CPU's compiled encoder and the torch ops (the path on other devices): the same
    # canvas, the same gradients of every parameter, the same running statistics.
    gen = torch.Generator().manual_seed(12)
    compiled, torch_ops = _twin_encoders(gen, 12, training)
    # No exact duplicates: where points tie, the torch ops give each the full gradient and the
    # compiled path gives it to one (test below).
    clouds = _clouds(gen, duplicates=False)
    clouds[1] = clouds[1][:, :3]  # a cloud without intensities
    weights = torch.randn(3, 12, 100, 100, generator=gen)
    out, expected = compiled.forward_compiled(clouds), torch_ops.forward_torch(clouds)
    assert out.is_contiguous(memory_format=torch.channels_last)
    torch.testing.assert_close(out, expected, rtol=1e-5, atol=1e-5)
    assert torch.equal(out.abs().sum(1) > 0, expected.abs().sum(1) > 0)
    _assert_same_gradients_and_buffers(compiled, torch_ops, out, expected, weights)


def test_points_that_need_a_gradient_take_the_torch_ops() -> None:
    encoder = PillarEncoder(GRID, channels=4).eval()
    cloud = _clouds(torch.Generator().manual_seed(13), (100,))[0].requires_grad_()
    encoder([cloud]).sum().backward()  # type: ignore[no-untyped-call]
    assert cloud.grad is not None and cloud.grad.abs().sum() > 0


def test_compiled_gradient_of_tied_points_goes_to_one() -> None:
    # Every point twice: the same pillars, means and (eval-mode) canvas, and the gradient of
    # the max through one of each pair of tied points, i.e. the gradient without the copies.
    gen = torch.Generator().manual_seed(14)
    encoder = PillarEncoder(GRID, channels=6).eval()
    with torch.no_grad():
        encoder.norm.weight.normal_(generator=gen)
    cloud = _clouds(gen, (300,), duplicates=False)[0]
    weights = torch.randn(1, 6, 100, 100, generator=gen)
    grads = []
    for points in (cloud, torch.cat([cloud, cloud])):
        encoder.zero_grad()
        out = encoder.forward_compiled([points])
        (out * weights).sum().backward()  # type: ignore[no-untyped-call]
        assert encoder.linear.weight.grad is not None
        grads.append((out.detach(), encoder.linear.weight.grad.clone()))
    torch.testing.assert_close(grads[1][0], grads[0][0])
    torch.testing.assert_close(grads[1][1], grads[0][1], rtol=1e-5, atol=1e-5)
