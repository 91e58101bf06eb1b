"""The model card's picture: one scan of held-out places, as three LiDAR rigs record it.

For the first location of each held-out family in the card worlds of
``benchmarks/pretrained_card.py`` (an unseen-seed world, the same crowd under every rig), the
middle scan of its first sequence: the simulator's true flow, then the checkpoint's motion map
from the scan of JRDB's two VLP-16s, of one VLP-16 and of an Ouster OS1-64.

    NUMBA_NUM_THREADS=1 PYTHONPATH=src python benchmarks/pretrained_figure.py \
        --checkpoint pretrained:egonemo-synth --worlds data/card-worlds --out card.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from egonemo import plots
from egonemo.demo_report import ground_truth_flow, middle_records
from egonemo.model.estimator import MoDEstimator
from egonemo.pretrained import resolve_checkpoint

RIGS = {0: "two VLP-16s (JRDB)", 1: "one VLP-16", 3: "Ouster OS1-64"}
"""Card-world index (``pretrained_card.SETUPS``) → column title."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--worlds", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    est = MoDEstimator.from_checkpoint(resolve_checkpoint(args.checkpoint), device="cpu")
    records = {i: middle_records(args.worlds / f"cache-{i}", "test_unknown_families") for i in RIGS}
    families: dict[str, str] = {}
    for loc in sorted(records[0]):
        families.setdefault(loc.split("-")[0], loc)
    fig, axes = plt.subplots(len(families), 1 + len(RIGS), figsize=(20, 5 * len(families)))
    for row, loc in enumerate(sorted(families.values())):
        rec = records[0][loc]
        xy, speed, heading = ground_truth_flow(args.worlds / "setup-0", rec)
        plots.plot_flow(axes[row, 0], xy, speed, heading, title=f"{loc}: true flow")
        for col, (i, title) in enumerate(RIGS.items(), start=1):
            field = est.estimate(records[i][loc].points)
            plots.plot_motion_map(axes[row, col], field, cell_m=1.0, title=f"from {title}")
        plots.add_colour_wheel(axes[row, 1])
    fig.suptitle("held-out families, unseen world: the packaged model from three rigs' scans")
    fig.tight_layout()
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
