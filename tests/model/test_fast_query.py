"""The CPU query path of LidarMoDField (numpy motion head) equals the model's torch forward."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from egonemo.model.estimator import MoDEstimator
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import preset


@pytest.mark.parametrize(("heading", "frame"), [("angle", "base"), ("vector", "geometry")])
def test_numpy_query_equals_torch_forward(heading: str, frame: str) -> None:
    torch.manual_seed(0)
    cfg = preset("motion-gs-freq-pni")
    head = dataclasses.replace(cfg.model.motion_head, heading=heading, frame=frame)
    cfg = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, motion_head=head))
    model = EgoNeMo(cfg.model)
    with torch.no_grad():  # non-trivial head weights, so every layer matters
        for p in model.motion_head.parameters():
            p.add_(0.3 * torch.randn_like(p))
    est = MoDEstimator.from_model(model, cfg, device="cpu")
    rng = np.random.default_rng(0)
    points = np.column_stack(
        [rng.uniform(-10, 10, (4000, 2)), rng.uniform(-0.7, 2, 4000), np.ones(4000)]
    )
    field = est.estimate(points.astype(np.float32))
    # Inside, on the edges and outside the crop (border values are clamped the same way).
    xy = np.vstack(
        [rng.uniform(-10, 10, (300, 2)), [[-10, -10], [9.99, 9.99], [15, -20], [0.1, 0.1]]]
    )
    fast = field.query(xy)
    with torch.no_grad():
        slow = model.motion(field.bev, torch.as_tensor(xy, dtype=torch.float32)[None]).reshape(
            len(xy)
        )
    for name in ("log_weights", "mean_speed", "std_speed", "std_heading", "rho"):
        torch.testing.assert_close(getattr(fast, name), getattr(slow, name), rtol=1e-4, atol=1e-5)
    # Headings compared on the circle. The geometry frame's φ is the angle of a bilinearly read
    # unit-vector field, which is short where φ turns quickly: there float32 rounding of the two
    # bilinear reads moves φ by up to ~1e-3 rad.
    turn = torch.remainder(fast.mean_heading - slow.mean_heading + math.pi, 2 * math.pi) - math.pi
    assert float(turn.abs().max()) < (2e-3 if frame == "geometry" else 1e-5)

    # Zero padding (the paper's features beyond the crop): the same on both paths, and
    # different from the border read outside the crop only.
    zeros = est.estimate(points.astype(np.float32), padding="zeros")
    with torch.no_grad():
        slow0 = model.motion(zeros.bev, torch.as_tensor(xy, dtype=torch.float32)[None],
                             padding="zeros").reshape(len(xy))  # fmt: skip
    fast0 = zeros.query(xy)
    torch.testing.assert_close(fast0.log_weights, slow0.log_weights, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(fast0.mean_speed, slow0.mean_speed, rtol=1e-4, atol=1e-5)
    inside = np.abs(xy).max(axis=1) < 9.9
    torch.testing.assert_close(fast0.mean_speed[inside], fast.mean_speed[inside])
    assert not torch.allclose(fast0.mean_speed[-2], fast.mean_speed[-2])  # (15, -20)


def test_predictor_fast_path_equals_the_mixture_path() -> None:
    from egonemo.predict import predict_trajectories

    torch.manual_seed(1)
    cfg = preset("motion")
    model = EgoNeMo(cfg.model)
    with torch.no_grad():
        for p in model.motion_head.parameters():
            p.add_(0.3 * torch.randn_like(p))
    rng = np.random.default_rng(1)
    points = np.column_stack(
        [rng.uniform(-10, 10, (3000, 2)), rng.uniform(-0.7, 2, 3000), np.ones(3000)]
    )
    field = MoDEstimator.from_model(model, cfg, device="cpu").estimate(points.astype(np.float32))

    class MixtureOnly:  # the same field without the optional query_arrays
        def query(self, xy):  # type: ignore[no-untyped-def]
            return field.query(xy)

        def log_prob(self, *args, **kwargs):  # type: ignore[no-untyped-def]
            return field.log_prob(*args, **kwargs)

        def contains(self, xy):  # type: ignore[no-untyped-def]
            return field.contains(xy)

    t = np.arange(7)[:, None] / 3.0
    observed = np.stack(
        [np.hstack([1.2 * t + x0, 0.3 * t + y0]) for x0, y0 in rng.uniform(-8, 6, (20, 2))]
    )
    fast = predict_trajectories(field, observed, dt_s=1 / 3, horizon=12, k=3)
    slow = predict_trajectories(MixtureOnly(), observed, dt_s=1 / 3, horizon=12, k=3)
    np.testing.assert_allclose(fast, slow, atol=1e-4)
