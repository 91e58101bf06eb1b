"""The test-time rotation ensemble (egonemo.model.ensemble), against its members computed by
hand: each member is the plain estimator on a cloud turned here with numpy."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.special import logsumexp

from egonemo import MoDEstimator
from egonemo.cli import main
from egonemo.field import MoDField
from egonemo.model.ensemble import LOG_ZERO, RotationEnsembleField, rotation_angles
from egonemo.model.estimator import save_checkpoint
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import EgoNeMoConfig
from egonemo.predict import predict_trajectories


def _turn(xy: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    out = np.array(xy, dtype=np.float64, copy=True)
    out[..., :2] = xy[..., :2] @ np.array([[c, -s], [s, c]]).T
    return out


def _cloud(seed: int, n: int = 3000) -> np.ndarray:
    """Points near the centres of the 0.2 m pillars (odd multiples of 0.1 m, ±0.05 m), so that
    quarter turns keep every point in the image of its own pillar, far from any edge."""
    rng = np.random.default_rng(seed)
    centres = 0.1 * (2 * rng.integers(-45, 45, (n, 2)) + 1)
    xy = centres + rng.uniform(-0.05, 0.05, (n, 2))
    z, i = rng.uniform(-1.5, 1.5, n), rng.uniform(0, 1, n)
    return np.column_stack([xy, z, i]).astype(np.float32)


@pytest.fixture
def estimator(make_config: Callable[..., EgoNeMoConfig]) -> MoDEstimator:
    cfg = make_config("motion-gs-freq-pni")
    model = EgoNeMo(cfg.model)
    model.train()
    with torch.no_grad():  # move the BN running statistics off their defaults
        model.encode([torch.as_tensor(_cloud(0)), torch.as_tensor(_cloud(1))])
    return MoDEstimator.from_model(model, cfg, device="cpu")


def _samples(n: int = 40, radius_m: float = 9.5) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(3)
    xy = rng.uniform(-radius_m, radius_m, (n, 2))
    xy = xy[np.hypot(*xy.T) < radius_m]  # inside every turned crop
    return xy, rng.uniform(0.0, 2.0, len(xy)), rng.uniform(0.0, 2 * math.pi, len(xy))


def test_rotation_angles() -> None:
    assert rotation_angles(1) == [0.0]
    np.testing.assert_allclose(rotation_angles(4), [0, math.pi / 2, math.pi, 3 * math.pi / 2])
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="rotations must be an integer >= 1"):
            rotation_angles(bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="rotations"):
        MoDEstimator.from_model(EgoNeMo(EgoNeMoConfig().model), EgoNeMoConfig(), rotations=0)


def test_ensemble_is_the_mean_of_its_turned_members(estimator: MoDEstimator) -> None:
    cloud = _cloud(5)
    r = 4
    field = MoDEstimator(estimator.model, estimator.config, estimator.device, rotations=r)
    ensemble = field.estimate(cloud)
    assert isinstance(ensemble, RotationEnsembleField) and isinstance(ensemble, MoDField)
    xy, speed, heading = _samples()
    members = []
    for k in range(r):  # member k: the plain model on the cloud turned by 2πk/4 here
        a = 2 * math.pi * k / r
        plain = estimator.estimate(_turn(cloud, a).astype(np.float32))
        members.append(plain.log_prob(_turn(xy, a), speed, heading + a))
    members_lp = np.stack(members)
    assert np.ptp(members_lp, axis=0).max() > 1e-2  # the members do differ
    expected = logsumexp(members_lp, axis=0) - math.log(r)
    np.testing.assert_allclose(ensemble.log_prob(xy, speed, heading), expected, atol=2e-5)
    assert ensemble.query(xy).num_components == r * estimator.model.num_components
    # The same with the fixed heading std of the paper's second NLL.
    std = math.radians(20)
    fixed = [
        estimator.estimate(_turn(cloud, a).astype(np.float32)).log_prob(
            _turn(xy, a), speed, heading + a, heading_std_rad=std
        )
        for a in rotation_angles(r)
    ]
    np.testing.assert_allclose(
        ensemble.log_prob(xy, speed, heading, heading_std_rad=std),
        logsumexp(np.stack(fixed), axis=0) - math.log(r),
        atol=2e-5,
    )


def test_one_rotation_is_the_plain_field(estimator: MoDEstimator) -> None:
    cloud = _cloud(6)
    plain = estimator.estimate(cloud)
    single = RotationEnsembleField([0.0], [plain])
    xy, speed, heading = _samples()
    np.testing.assert_allclose(
        single.log_prob(xy, speed, heading), plain.log_prob(xy, speed, heading), atol=1e-6
    )


def test_ensemble_turns_with_the_scan(estimator: MoDEstimator) -> None:
    """The turns form a group: the ensemble of a scan turned by a quarter is the ensemble of
    the scan, turned (to float error), though no single reading is."""
    est = MoDEstimator(estimator.model, estimator.config, estimator.device, rotations=4)
    cloud = _cloud(7)
    quarter = math.pi / 2
    xy, speed, heading = _samples()
    turned_cloud = _turn(cloud, quarter).astype(np.float32)
    a = est.estimate(cloud).log_prob(xy, speed, heading)
    b = est.estimate(turned_cloud).log_prob(_turn(xy, quarter), speed, heading + quarter)
    np.testing.assert_allclose(a, b, atol=1e-4)
    plain_a = estimator.estimate(cloud).log_prob(xy, speed, heading)
    plain_b = estimator.estimate(turned_cloud).log_prob(
        _turn(xy, quarter), speed, heading + quarter
    )
    assert np.abs(plain_a - plain_b).max() > 1e-2


def test_corners_average_only_the_members_that_see_them(estimator: MoDEstimator) -> None:
    est = MoDEstimator(estimator.model, estimator.config, estimator.device, rotations=8)
    field = est.estimate(_cloud(8))
    assert isinstance(field, RotationEnsembleField)
    k = estimator.model.num_components
    # (9.5, 9.5) is 13.4 m out: inside the members turned by 0, ±90°, 180° (the crop maps onto
    # itself), outside those turned by odd multiples of 45°, which would put it 13.4 m along
    # an axis; (12, 0) the other way round (turned by 45° it is at (8.5, 8.5)). (0, 5) is inside
    # all eight; (15, 0) inside none, so all eight answer, each with its border features.
    where = np.array([[9.5, 9.5], [12.0, 0.0], [0.0, 5.0], [15.0, 0.0]])
    lw = field.query_arrays(where)[0]
    member_lw = lw.reshape(4, 8, k)
    seen = np.array([True, False] * 4)
    for row, members_seeing in enumerate([seen, ~seen]):
        np.testing.assert_array_equal(member_lw[row, ~members_seeing], LOG_ZERO)
        np.testing.assert_allclose(
            logsumexp(member_lw[row, members_seeing], axis=1), math.log(1 / 4), atol=1e-6
        )
    for row in (2, 3):
        np.testing.assert_allclose(logsumexp(member_lw[row], axis=1), math.log(1 / 8), atol=1e-6)
    for row in range(4):
        np.testing.assert_allclose(logsumexp(lw[row]), 0.0, atol=1e-6)  # weights sum to 1
    # The frequency is averaged with the same shares, and the map is it at the cell centres.
    members = field.members
    corner = np.array([[9.5, 9.5]])
    by_hand = np.mean(
        [members[j].frequency(_turn(corner, a)) for j, a in enumerate(field.angles) if seen[j]]
    )
    np.testing.assert_allclose(field.frequency(corner), [by_hand], atol=1e-6)
    fmap = field.frequency_map()
    n = estimator.model.grid.num_cells
    assert tuple(fmap.shape) == (n, n)
    centre = estimator.model.grid.cell_centres()
    np.testing.assert_allclose(
        fmap[3, 60].item(),
        field.frequency(np.array([[centre[60].item(), centre[3].item()]]))[0],
        atol=1e-6,
    )


def test_trajectory_predictor_runs_on_an_ensemble(estimator: MoDEstimator) -> None:
    est = MoDEstimator(estimator.model, estimator.config, estimator.device, rotations=3)
    field = est.estimate(_cloud(9))
    history = np.array([[[0.0, 0.0], [0.4, 0.1], [0.8, 0.2]]])
    paths = predict_trajectories(field, history, dt_s=1 / 3, horizon=12, k=3)
    assert paths.shape == (1, 3, 12, 2) and np.isfinite(paths).all()


def test_cli_rotations(
    tmp_path: Path, make_config: Callable[..., EgoNeMoConfig], capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = make_config("motion-gs-freq-pni")
    ckpt = tmp_path / "model.ckpt"
    save_checkpoint(ckpt, EgoNeMo(cfg.model), cfg, seed=0, step=0)
    scan = tmp_path / "scan.npy"
    np.save(scan, _cloud(10))
    out = tmp_path / "mod.csv"
    args = ["estimate", "--checkpoint", str(ckpt), "--scan", str(scan), "--out", str(out)]
    assert main([*args, "--device", "cpu", "--rotations", "4", "--set", "step_m=1.0"]) == 0
    printed = capsys.readouterr().out
    assert "rotations: 4" in printed and "K=12 components (4 rotations x 3)" in printed
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert rows.shape == (100 * 4 * EgoNeMo(cfg.model).num_components, 11)
    assert main([*args, "--rotations", "0"]) != 0
    assert "rotations must be an integer >= 1, got 0" in capsys.readouterr().err
