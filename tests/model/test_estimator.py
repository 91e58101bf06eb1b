from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch

from egonemo import MoDEstimator
from egonemo.errors import DataError, EgonemoError
from egonemo.field import MoDField
from egonemo.model.estimator import CheckpointError, load_checkpoint, save_checkpoint
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import EgoNeMoConfig


def _cloud(seed: int, n: int = 2000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (rng.uniform(-1, 1, (n, 4)) * [10, 10, 1.5, 1]).astype(np.float32)


@pytest.fixture
def trained(
    tmp_path: Path, make_config: Callable[..., EgoNeMoConfig]
) -> tuple[Path, EgoNeMo, EgoNeMoConfig]:
    cfg = make_config("motion-gs-freq-pni")
    model = EgoNeMo(cfg.model)
    model.train()
    with torch.no_grad():  # move the BN running statistics off their defaults
        model.encode([torch.as_tensor(_cloud(0)), torch.as_tensor(_cloud(1))])
    path = tmp_path / "ckpt" / "last.ckpt"
    save_checkpoint(path, model, cfg, seed=3, step=17, data_manifest_hash="abc123")
    return path, model, cfg


def test_checkpoint_round_trip(trained: tuple[Path, EgoNeMo, EgoNeMoConfig]) -> None:
    path, model, cfg = trained
    payload, loaded_cfg = load_checkpoint(path)
    assert loaded_cfg == cfg
    assert (payload["seed"], payload["step"], payload["data_manifest_hash"]) == (3, 17, "abc123")
    assert not list(path.parent.glob(".*.tmp"))  # the atomic write left no temporary file
    est = MoDEstimator.from_checkpoint(path, device="cpu")
    ref = MoDEstimator.from_model(model, cfg)
    xy = np.array([[0.0, 0.0], [3.3, -2.1], [-9.0, 9.5]])
    speed, heading = np.array([1.0, 1.3, 0.2]), np.array([0.1, 3.0, 6.2])
    a = est.estimate(_cloud(5)).log_prob(xy, speed, heading)
    b = ref.estimate(_cloud(5)).log_prob(xy, speed, heading)
    np.testing.assert_allclose(a, b, rtol=1e-6)


def test_field_api(trained: tuple[Path, EgoNeMo, EgoNeMoConfig]) -> None:
    est = MoDEstimator.from_checkpoint(trained[0])
    field = est.estimate(_cloud(6)[:, :3])  # (N, 3) is accepted too
    assert isinstance(field, MoDField)
    xy = np.array([[0.5, 0.5], [-4.0, 2.0], [10.0, 0.0]])
    mix = field.query(xy)
    assert mix.batch_shape == (3,) and mix.num_components == 3
    speed, heading = np.array([1.0, 0.5, 2.0]), np.array([0.0, 1.0, 2.0])
    lp = field.log_prob(xy, speed, heading)
    assert lp.shape == (3,) and lp.dtype == np.float64
    np.testing.assert_allclose(
        lp, mix.log_prob(torch.tensor(speed), torch.tensor(heading)).double().numpy(), rtol=1e-5
    )
    lp20 = field.log_prob(xy, speed, heading, heading_std_rad=np.radians(20))
    assert lp20.shape == (3,) and not np.allclose(lp, lp20)
    assert field.contains(xy).tolist() == [True, True, False]
    # Frequency: in [0, 1], and at a cell centre it is that cell of the map.
    freq = field.frequency(np.array([[-9.9, -9.9], [0.1, 0.3]]))
    fmap = field.frequency_map()
    assert ((freq >= 0) & (freq <= 1)).all()
    np.testing.assert_allclose(freq, [fmap[0, 0].item(), fmap[51, 50].item()], rtol=1e-6)


def test_estimate_batch_equals_one_by_one(trained: tuple[Path, EgoNeMo, EgoNeMoConfig]) -> None:
    est = MoDEstimator.from_checkpoint(trained[0])
    # Clouds of very different sizes (one of a single point) are padded into one batch.
    clouds = [_cloud(7), _cloud(8, n=10), _cloud(9, n=1)]
    fields = est.estimate_batch(clouds)
    xy = np.array([[1.0, -1.0], [0.0, 4.0]])
    for cloud, field in zip(clouds, fields, strict=True):
        one = est.estimate(cloud)
        np.testing.assert_allclose(
            field.log_prob(xy, [1.0, 1.0], [0.0, 3.0]),
            one.log_prob(xy, [1.0, 1.0], [0.0, 3.0]),
            rtol=1e-5,
        )
    with pytest.raises(DataError, match=r"scans\[1\] holds no points"):
        est.estimate_batch([_cloud(7), _cloud(9, n=0)])  # what read_scan refuses, refused


def test_motion_only_model_has_no_frequency(
    tmp_path: Path, make_config: Callable[..., EgoNeMoConfig]
) -> None:
    cfg = make_config("motion", "occupancy")
    path = tmp_path / "m.ckpt"
    save_checkpoint(path, EgoNeMo(cfg.model), cfg, seed=0, step=0)
    field = MoDEstimator.from_checkpoint(path).estimate(_cloud(1))
    assert field.query(np.zeros((2, 2))).batch_shape == (2,)
    with pytest.raises(EgonemoError, match="no frequency head"):
        field.frequency(np.zeros((1, 2)))


def test_checkpoint_errors(tmp_path: Path, trained: tuple[Path, EgoNeMo, EgoNeMoConfig]) -> None:
    with pytest.raises(CheckpointError, match="does not exist"):
        MoDEstimator.from_checkpoint(tmp_path / "missing.ckpt")
    truncated = tmp_path / "truncated.ckpt"
    truncated.write_bytes(trained[0].read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="cannot be read"):
        MoDEstimator.from_checkpoint(truncated)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(CheckpointError, match="not an egonemo checkpoint"):
        MoDEstimator.from_checkpoint(foreign)
    payload, _ = load_checkpoint(trained[0])
    payload["config"]["model"]["backbone"]["out_channels"] = 16  # config and weights disagree
    mismatched = tmp_path / "mismatched.ckpt"
    torch.save(payload, mismatched)
    with pytest.raises(CheckpointError, match="do not fit"):
        MoDEstimator.from_checkpoint(mismatched)
    del payload["step"]
    torch.save(payload, mismatched)
    with pytest.raises(CheckpointError, match="lacks the keys step"):
        MoDEstimator.from_checkpoint(mismatched)


def test_log_prob_rejects_velocities_that_do_not_match_positions(
    trained: tuple[Path, EgoNeMo, EgoNeMoConfig],
) -> None:
    field = MoDEstimator.from_checkpoint(trained[0]).estimate(_cloud(6))
    with pytest.raises(ValueError, match=r"xy \(1, 2\), speed \(3,\), heading \(3,\)"):
        field.log_prob(np.zeros((1, 2)), np.ones(3), np.zeros(3))  # one position, 3 velocities
    with pytest.raises(ValueError, match=r"xy \(2, 2\), speed \(3,\)"):
        field.log_prob(np.zeros((2, 2)), np.ones(3), np.zeros(3))
