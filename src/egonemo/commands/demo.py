"""``egonemo demo``: the most complete end-to-end path that exists so far.

Until the synthetic world, readers, model and predictor land, the demo exercises the core of
the method for real: it draws walking velocities from a known two-way corridor flow whose
headings straddle the 0/2π seam, fits a K-component SWGMM to them by gradient descent through
``SWGMM.from_raw`` (the path the motion head trains on), and reports held-out NLLs of the fit
against the true mixture and a position-agnostic reference (one Gaussian speed, uniform heading).
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass

from egonemo.commands._common import add_config_arguments, resolve_config


@dataclass(frozen=True)
class DemoConfig:
    """Settings of ``egonemo demo``."""

    seed: int = 0
    """Seed of every random draw (samples, initialisation)."""
    num_samples: int = 4000
    """Velocity samples drawn from the true flow for fitting (as many again are held out)."""
    num_components: int = 3
    """K of the fitted mixture."""
    steps: int = 400
    """Adam steps of the fit."""
    learning_rate: float = 0.05
    """Adam learning rate of the fit."""


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser("demo", help="run the main job end to end and report what it did")
    add_config_arguments(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from egonemo.mixture import SWGMM
    from egonemo.reference import fit_swgmm

    cfg = resolve_config(DemoConfig, args)
    gen = torch.Generator().manual_seed(cfg.seed)
    # A corridor along x: most walk "east" with headings around 0 rad (crossing the 0/2π seam),
    # fewer walk "west" a little slower; speed and heading mildly correlated when turning.
    truth = SWGMM(
        weights=torch.tensor([0.6, 0.4], dtype=torch.float64),
        mean_speed=torch.tensor([1.35, 1.1], dtype=torch.float64),
        mean_heading=torch.tensor([0.05, math.pi], dtype=torch.float64),
        cov=torch.tensor(
            [[[0.04, 0.01], [0.01, 0.09]], [[0.03, -0.005], [-0.005, 0.06]]], dtype=torch.float64
        ),
    )
    speed, heading = truth.sample(2 * cfg.num_samples, generator=gen)
    fit_s, test_s = speed[: cfg.num_samples], speed[cfg.num_samples :]
    fit_a, test_a = heading[: cfg.num_samples], heading[cfg.num_samples :]

    print(f"[1/3] drew {2 * cfg.num_samples} velocities from a two-way corridor flow")
    start = time.perf_counter()
    fitted = fit_swgmm(
        fit_s, fit_a, cfg.num_components, cfg.steps, cfg.learning_rate, seed=cfg.seed
    )
    elapsed = time.perf_counter() - start
    print(
        f"[2/3] fitted a K={cfg.num_components} SWGMM by Adam: {cfg.steps} steps in {elapsed:.1f} s"
    )

    with torch.no_grad():
        nll_fit = -fitted.log_prob(test_s, test_a).mean().item()
        nll_true = -truth.log_prob(test_s, test_a).mean().item()
        std = test_s.std().item()
        nll_ref = (
            0.5 * math.log(2 * math.pi * std**2)
            + 0.5 * ((test_s - test_s.mean()) ** 2).mean().item() / std**2
            + math.log(2 * math.pi)
        )
    print("[3/3] held-out NLL (nats per sample, lower is better)")
    print(f"      true mixture                    {nll_true:7.3f}")
    print(f"      fitted SWGMM                    {nll_fit:7.3f}")
    print(f"      reference (Gaussian speed, uniform heading) {nll_ref:7.3f}")
    modes = fitted.modes()
    for w, s, a in zip(modes.weights, modes.speed_mps, modes.heading_rad, strict=True):
        print(f"      mode: weight {w:.2f}  speed {s:.2f} m/s  heading {math.degrees(a):6.1f} deg")
    print(
        "This demo covers the mixture at the core of the method. The synthetic world, the "
        "LiDAR model, training and trajectory prediction join it as they land."
    )
    return 0 if nll_fit < nll_ref else 1
