"""Which EgoNeMo-HMP settings predict best, on held-out locations.

Every variant is EgoNeMo-HMP on the same maps (one trained checkpoint's estimate of each scan,
computed once and shared) and the same windows, with one group of :class:`HMPConfig` settings
changed from the paper's reading; constant velocity is the yardstick. For each part of the
unknown split (new places of trained families, places of held-out families) it prints minADE
and minFDE (k = 3) at each horizon and the ratio of minADE to constant velocity's, and writes
them as CSV::

    NUMBA_NUM_THREADS=1 python benchmarks/ablation_hmp.py --data demo_out/data \\
        --checkpoint demo_out/runs/ours/checkpoints/best.ckpt --out benchmarks/ablation-hmp

T = 48 needs sequences longer than 16 s of future plus the observed history, longer than the
demo's: simulate a world for it with another seed (all its places are then new to the model,
and ``--splits ... train`` adds the trained families' ones).

``--variants`` picks some (default: all of :data:`VARIANTS`); a variant whose settings this
build does not have is skipped with a message, so the script runs on older checkouts too.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import functools
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from egonemo.errors import EgonemoError
from egonemo.model.estimator import MoDEstimator
from egonemo.predict.baselines import CVMConfig
from egonemo.predict.evaluate import EvaluationResult, MethodConfig, evaluate
from egonemo.predict.hmp import HMPConfig
from egonemo.predict.on_dataset import inside_map, open_split, pool_windows
from egonemo.predict.tracks import WindowConfig, Windows

#: Variant name → HMPConfig settings changed from the defaults (the paper's reading).
VARIANTS: dict[str, dict[str, Any]] = {
    "paper (defaults)": {},
    "speed: mean-vector length": {"observed_speed": "mean_vector"},
    "speed: observed kept": {"speed_source": "observed"},
    "kernel σ_t 0.5 s": {"sigma_t_s": 0.5},
    "kernel σ_t 3 s": {"sigma_t_s": 3.0},
    "σ_θ 0.4 rad per step": {"heading_std_rate_rad_per_s": 0.4 * 3.0},
    "σ_θ 0.1 rad/s": {"heading_std_rate_rad_per_s": 0.1},
    "mode velocity: map": {"mode_velocity": "map"},
    "anchor: previous": {"anchor": "previous"},
    "anchor: appendix": {"anchor": "appendix"},
    "β 1": {"beta": 1.0},
    "β 20": {"beta": 20.0},
    "outside crop: query": {"outside_crop": "query"},
    "start: stop-aware": {"start": "stop_aware"},
    "mean-vector + σ_t 0.5 s": {"observed_speed": "mean_vector", "sigma_t_s": 0.5},
    "mean-vector + σ_t 1 s": {"observed_speed": "mean_vector", "sigma_t_s": 1.0},
    "mean-vector + σ_θ 0.4 rad per step": {
        "observed_speed": "mean_vector",
        "heading_std_rate_rad_per_s": 0.4 * 3.0,
    },
    "mean-vector + outside crop: query": {"observed_speed": "mean_vector", "outside_crop": "query"},
    "mean-vector + stop-aware, walk prob 0.9": {
        "observed_speed": "mean_vector",
        "start": "stop_aware",
        "start_walk_prob": 0.9,
    },
    "mean-vector + stop-aware 0.9 + σ_θ 0.4 rad per step": {
        "observed_speed": "mean_vector",
        "start": "stop_aware",
        "start_walk_prob": 0.9,
        "heading_std_rate_rad_per_s": 0.4 * 3.0,
    },
    "mean-vector + map mode": {"observed_speed": "mean_vector", "mode_velocity": "map"},
    # Outside the crop with the defaults: the crop's border features, or the paper's zero
    # features ("padding" is the map's setting, not HMP's: `egonemo predict --set padding=...`).
    "outside crop: query, border features": {"outside_crop": "query"},
    "outside crop: query, zero features (the paper's)": {
        "outside_crop": "query",
        "padding": "zeros",
    },
    "mean-vector + map mode + stop-aware": {
        "observed_speed": "mean_vector",
        "mode_velocity": "map",
        "start": "stop_aware",
    },
}

#: Split of the world → its title in the table. ``train`` is for a world of another seed than
#: the model's: its places are new to the model too (and its families trained ones).
PARTS = {
    "test_unknown_locations": "new places of trained families",
    "test_unknown_families": "places of held-out families",
    "train": "trained families, a world of another seed",
}


def hmp_config(settings: dict[str, Any]) -> HMPConfig | None:
    """The defaults with ``settings`` changed (``padding`` is the map's, not HMP's); None when
    this build lacks one of them."""
    names = {f.name for f in dataclasses.fields(HMPConfig)}
    hmp = {k: v for k, v in settings.items() if k != "padding"}
    if not set(hmp) <= names:
        return None
    return dataclasses.replace(HMPConfig(), **hmp)


def row(part: str, name: str, res: EvaluationResult, cvm: EvaluationResult) -> dict[str, Any]:
    s, c = res.summary, cvm.summary
    out: dict[str, Any] = {"part": part, "variant": name, "windows": res.counts.windows}
    for i, h in enumerate(s.horizons):
        out[f"minADE@{h}"] = float(s.ade_min[i])
        out[f"minFDE@{h}"] = float(s.fde_min[i])
        out[f"ADE/CV@{h}"] = float(s.ade_min[i] / c.ade_min[i])
    return out


def markdown(rows: list[dict[str, Any]], horizons: list[int]) -> str:
    head = ["part", "variant", *(f"minADE / minFDE, T = {h}" for h in horizons)]
    head += [f"ADE ÷ CV, T = {h}" for h in horizons]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["part"], r["variant"]]
        cells += [f"{r[f'minADE@{h}']:.3f} / {r[f'minFDE@{h}']:.3f}" for h in horizons]
        cells += [f"{r[f'ADE/CV@{h}']:.3f}" for h in horizons]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="a synthetic world (raw)")
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True, help="folder for the CSV and table")
    parser.add_argument("--horizons", type=int, nargs="+", default=[12, 24, 48])
    parser.add_argument("--variants", nargs="+", help="names of VARIANTS (default: all)")
    parser.add_argument(
        "--splits",
        nargs="+",
        default=["test_unknown_locations", "test_unknown_families"],
        choices=list(PARTS),
        help="parts of the world to predict on (train: only for a world of another seed)",
    )
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args(argv)

    names = args.variants or list(VARIANTS)
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        parser.error(f"unknown variants {unknown}; known: {list(VARIANTS)}")
    estimator = MoDEstimator.from_checkpoint(args.checkpoint, device=args.device)
    windows_cfg = WindowConfig(future_steps=max(args.horizons))
    dt_s = 1.0 / windows_cfg.fps
    rows: list[dict[str, Any]] = []
    for split in args.splits:
        part = PARTS[split]
        try:
            sequences = open_split(args.data, split)
        except EgonemoError as err:
            print(f"skipping {part}: {err}", file=sys.stderr)
            continue
        start = time.perf_counter()
        pooled = pool_windows(sequences, estimator.estimate, windows_cfg)
        keep = inside_map(pooled)
        windows = Windows(*(np.asarray(a)[keep] for a in pooled.windows))
        map_for = functools.lru_cache(maxsize=None)(pooled.map_for)  # one estimate per scan
        zero_padded = functools.partial(estimator.estimate, padding="zeros")
        zeros_for = functools.lru_cache(maxsize=None)(
            pool_windows(sequences, zero_padded, windows_cfg).map_for
        )
        cvm = evaluate(windows, map_for, "cvm", args.horizons, dt_s)
        rows.append(row(part, "constant velocity", cvm, cvm))
        if "observed_speed" in {f.name for f in dataclasses.fields(CVMConfig)}:
            robust = MethodConfig(cvm=CVMConfig(observed_speed="mean_vector"))
            cvm_mv = evaluate(windows, map_for, "cvm", args.horizons, dt_s, robust)
            rows.append(row(part, "constant velocity, mean-vector speed", cvm_mv, cvm))
        for name in names:
            hmp = hmp_config(VARIANTS[name])
            if hmp is None:
                print(f"skipping {name!r}: this build has no {VARIANTS[name]}", file=sys.stderr)
                continue
            maps = zeros_for if VARIANTS[name].get("padding") == "zeros" else map_for
            res = evaluate(windows, maps, "hmp", args.horizons, dt_s, MethodConfig(hmp=hmp))
            rows.append(row(part, name, res, cvm))
            print(markdown(rows[-1:], args.horizons).splitlines()[-1], flush=True)
        print(f"{part}: {len(windows.t_now_s)} windows, {time.perf_counter() - start:.0f} s")
    if not rows:
        print("no part of the unknown split to predict on", file=sys.stderr)
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "ablation-hmp.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    table = markdown(rows, args.horizons)
    (args.out / "ablation-hmp.md").write_text(table + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
