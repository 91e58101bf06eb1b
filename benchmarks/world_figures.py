"""The synthetic world's figures, read back from its files through ``egonemo.load_sequence``.

- flow agreement: per location with two or more sequences, the weighted cosine of the per-cell
  (1 m) mean walking velocities of its first two sequences (moving samples, speed ≥ 0.3 m/s),
  its mean over locations and the same pooled over all their cells;
- labelled moving people inside the robot's 20 m × 20 m crop at every scan (median,
  quartiles, 90th percentile);
- the share of motion samples slower than 1 mm/s;
- the families held out of training (test_unknown families never in train).

    NUMBA_NUM_THREADS=1 PYTHONPATH=src python benchmarks/world_figures.py --data WORLD
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np
import yaml

from egonemo import load_sequence
from egonemo.sim.stats import flow_agreement_terms, moving_in_crop, share_below


def location_of(sequence: str) -> str:
    return sequence.rsplit("_", 1)[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, help="a world written by egonemo simulate")
    args = parser.parse_args()
    splits = yaml.safe_load((Path(args.data) / "splits.yaml").read_text())
    families = splits["locations"]
    names = [*splits["train"], *splits["test_known"], *splits["test_unknown"]]
    samples: dict[str, np.ndarray] = {}
    in_crop: list[np.ndarray] = []
    for name in sorted(names):
        seq = load_sequence(args.data, name)
        samples[name] = seq.motion_samples()
        in_crop.append(moving_in_crop(samples[name], seq.timestamps_s, seq.world_T_base))
    by_location: dict[str, list[str]] = defaultdict(list)
    for name in sorted(names):
        by_location[location_of(name)].append(name)
    agreement: dict[str, list[float]] = defaultdict(list)
    pooled = np.zeros(2)
    print("| location | family | flow agreement (cosine) |\n|---|---|---|")
    for location, seqs in sorted(by_location.items()):
        if len(seqs) < 2:
            continue
        terms = flow_agreement_terms(samples[seqs[0]], samples[seqs[1]])
        pooled += terms
        value = terms[0] / terms[1] if terms[1] > 0 else float("nan")
        agreement[families[location]].append(value)
        print(f"| {location} | {families[location]} | {value:.2f} |")
    every = np.concatenate(list(samples.values()))
    counts = np.concatenate(in_crop)
    all_agreement = [v for vs in agreement.values() for v in vs]
    train_families = {families[location_of(s)] for s in splits["train"]}
    held_out = sorted({families[location_of(s)] for s in splits["test_unknown"]} - train_families)
    print()
    print(
        "per family:", ", ".join(f"{f} {np.nanmean(v):.2f}" for f, v in sorted(agreement.items()))
    )
    print(
        f"flow agreement: mean {np.nanmean(all_agreement):.2f}, "
        f"median {np.nanmedian(all_agreement):.2f} over {len(all_agreement)} locations; "
        f"pooled over all their cells {pooled[0] / pooled[1]:.2f}"
    )
    q1, median, q3, p90 = np.percentile(counts, [25, 50, 75, 90])
    print(
        f"labelled moving people in the 20 m crop per scan: median {median:.0f} "
        f"(quartiles {q1:.0f}–{q3:.0f}), p90 {p90:.0f}, max {counts.max()} over "
        f"{len(counts)} scans"
    )
    print(f"samples slower than 1 mm/s: {share_below(every, 1e-3):.2%} of {len(every)}")
    print(f"families held out of training: {held_out or 'none'}")


if __name__ == "__main__":
    main()
