"""Rotation self-distillation: the teacher is the test-time rotation ensemble (checked against
:class:`~egonemo.model.ensemble.RotationEnsembleField`), the loss a Monte Carlo cross-entropy
(checked against the closed-form entropy of a Gaussian)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest
import torch

from egonemo import MoDEstimator
from egonemo.config import ConfigError
from egonemo.mixture import SWGMM
from egonemo.model.batch import Batch
from egonemo.model.ensemble import LOG_ZERO, combine_members
from egonemo.model.losses import distillation_nll
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import EgoNeMoConfig, LossConfig
from tests.model.test_ensemble import _cloud


def _gaussian(speed: float, heading: float, std_s: float, std_h: float, rho: float) -> SWGMM:
    """One component at each of 2 × 3 positions."""

    def full(v: float) -> torch.Tensor:
        return torch.full((2, 3, 1), v, dtype=torch.float64)

    return SWGMM.from_parameters(
        full(0.0), full(speed), full(heading), full(std_s), full(std_h), full(rho)
    )


def test_distillation_of_a_mixture_into_itself_is_its_entropy() -> None:
    # A narrow heading (0.2 rad) wraps nothing away: the entropy of the bivariate normal,
    # log(2πe σ_s σ_h √(1 − ρ²)), worked out by hand: 1.3956 nat.
    mix = _gaussian(1.2, 3.0, 0.3, 0.2, 0.4)
    mask = torch.tensor([[True, True, False], [True, False, False]])
    expected = math.log(2 * math.pi * math.e * 0.3 * 0.2 * math.sqrt(1 - 0.4**2))
    got = distillation_nll(mix, mix, mask, 40_000, torch.Generator().manual_seed(0))
    assert float(got) == pytest.approx(expected, abs=0.01)


def test_distillation_is_a_cross_entropy_with_no_gradient_to_the_teacher() -> None:
    # Student N(1, 0.5²) in speed against a teacher at N(1.5, 0.3²), same heading law: the
    # cross-entropy is the teacher's entropy plus KL = log(0.5/0.3) + (0.3² + 0.5²)/(2·0.5²) − 1/2.
    teacher = _gaussian(1.5, 1.0, 0.3, 0.2, 0.0)
    mean = torch.full((2, 3, 1), 1.0, dtype=torch.float64, requires_grad=True)
    p = teacher.parameters()
    student = SWGMM.from_parameters(p[0], mean, p[2], torch.full_like(p[3], 0.5), p[4], p[5])
    mask = torch.ones(2, 3, dtype=torch.bool)
    gen = torch.Generator().manual_seed(1)
    got = distillation_nll(student, teacher, mask, 40_000, gen)
    entropy = math.log(2 * math.pi * math.e * 0.3 * 0.2)
    kl = math.log(0.5 / 0.3) + (0.3**2 + (1.5 - 1.0) ** 2) / (2 * 0.5**2) - 0.5
    assert float(got.detach()) == pytest.approx(entropy + kl, abs=0.01)
    got.backward()
    assert mean.grad is not None and float(mean.grad.sum()) < 0  # pulled up towards 1.5


def test_combine_members_turns_headings_back_and_shares_weights() -> None:
    r, b, m = 2, 1, 2
    members = SWGMM.from_parameters(
        torch.zeros(r * b, m, 1),
        torch.tensor([[[1.0], [1.0]], [[2.0], [2.0]]]),
        torch.tensor([[[0.5], [0.5]], [[0.5 + math.pi], [0.5 + math.pi]]]),
        torch.full((r * b, m, 1), 0.3),
        torch.full((r * b, m, 1), 0.2),
        torch.zeros(r * b, m, 1),
    )
    inside = torch.tensor([[True, True], [True, False]])  # member 1 misses position 1
    mix = combine_members(members, [0.0, math.pi], inside)
    assert mix.batch_shape == (1, 2) and mix.num_components == 2
    torch.testing.assert_close(mix.mean_heading, torch.full((1, 2, 2), 0.5))
    torch.testing.assert_close(mix.mean_speed[0, 0], torch.tensor([1.0, 2.0]))
    torch.testing.assert_close(mix.weights[0, 0], torch.tensor([0.5, 0.5]))
    torch.testing.assert_close(mix.weights[0, 1], torch.tensor([1.0, 0.0]))
    assert float(mix.log_weights[0, 1, 1]) < LOG_ZERO / 2


def test_rotation_teacher_is_the_test_time_ensemble(
    make_config: Callable[..., EgoNeMoConfig],
) -> None:
    cfg = make_config("motion-gs-freq-pni")
    model = EgoNeMo(cfg.model)
    model.train()
    clouds = [torch.as_tensor(_cloud(0)), torch.as_tensor(_cloud(1))]
    with torch.no_grad():  # move the BN running statistics off their defaults
        model.encode(clouds)
    rng = np.random.default_rng(2)
    xy = rng.uniform(-9.9, 9.9, (2, 30, 2))  # corners included: shares differ there
    mask = torch.ones(2, 30, dtype=torch.bool)
    mask[1, 20:] = False
    batch = Batch(
        points=clouds,
        occupancy=None,
        motion_xy=torch.as_tensor(xy, dtype=torch.float32),
        motion_speed_mps=torch.ones(2, 30),
        motion_heading_rad=torch.zeros(2, 30),
        motion_mask=mask,
    )
    teacher = model.rotation_teacher(batch, 4)
    assert model.training  # its mode is given back
    assert teacher.batch_shape == (2, 30) and teacher.num_components == 4 * 3
    speed, heading = rng.uniform(0.2, 2.0, 30), rng.uniform(0.0, 2 * math.pi, 30)
    est = MoDEstimator.from_model(model, cfg, device="cpu", rotations=4)
    for j, cloud in enumerate(clouds):
        n = int(mask[j].sum())
        want = est.estimate(cloud.numpy()).log_prob(xy[j, :n], speed[:n], heading[:n])
        got = teacher[j, :n].log_prob(torch.as_tensor(speed[:n]), torch.as_tensor(heading[:n]))
        np.testing.assert_allclose(got.double().numpy(), want, atol=2e-4)


def test_distillation_joins_the_training_losses(
    make_config: Callable[..., EgoNeMoConfig],
) -> None:
    cfg = make_config("motion-gs-freq-pni")
    model = EgoNeMo(cfg.model)
    clouds = [torch.as_tensor(_cloud(0)), torch.as_tensor(_cloud(1))]
    rng = np.random.default_rng(4)
    batch = Batch(
        points=clouds,
        occupancy=None,
        motion_xy=torch.as_tensor(rng.uniform(-8, 8, (2, 10, 2)), dtype=torch.float32),
        motion_speed_mps=torch.as_tensor(rng.uniform(0, 2, (2, 10)), dtype=torch.float32),
        motion_heading_rad=torch.as_tensor(rng.uniform(0, 6, (2, 10)), dtype=torch.float32),
        motion_mask=torch.ones(2, 10, dtype=torch.bool),
        frequency_score=torch.zeros(2, 100, 100),
        visible=torch.zeros(2, 100, 100, dtype=torch.bool),
    )
    loss = dataclasses.replace(cfg.loss, distill_weight=0.5, distill_rotations=2)
    outputs = model(batch)
    with pytest.raises(ValueError, match="rotation teacher"):
        model.compute_losses(outputs, batch, loss)
    teacher = model.rotation_teacher(batch, 2)
    losses = model.compute_losses(outputs, batch, loss, teacher)
    assert losses.distill is not None and float(losses.distill) > 0
    plain = model.compute_losses(outputs, batch, cfg.loss)
    assert float(losses.total) == pytest.approx(float(plain.total) + 0.5 * float(losses.distill))
    losses.total.backward()  # the graph reaches the student only
    assert all(p.grad is not None for p in model.motion_head.parameters())


@pytest.mark.parametrize(
    ("field", "value"),
    [("distill_weight", -1.0), ("distill_rotations", 1), ("distill_samples", 0)],
)
def test_distillation_settings_are_checked(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=f"loss.{field}"):
        LossConfig(**{field: value})  # type: ignore[arg-type]
