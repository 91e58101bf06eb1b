"""The paper's ablation table: the five presets × two inputs, several seeds, on one cache.

    PYTHONPATH=src python benchmarks/ablation.py --cache CACHE --out DIR \\
        [--seeds 0 1 2] [--all-seeds-for motion-gs-freq-pni motion] [--epochs 5] \\
        [--set KEY=VALUE ...] [--scan-every 1] [--shard K/N] [--reuse RUN ...]
        [--inputs points occupancy]

Every run trains with the demo's network and recipe (``egonemo.demo.DEMO_MODEL``, the same
network ``egonemo demo`` trains) plus ``--set`` overrides; the presets listed in
``--all-seeds-for`` (with ``points`` input) run every seed of ``--seeds``, the others the first
seed only. Runs are resumable: a run whose folder holds ``best.ckpt`` and the same resolved
config is reused, so a killed table continues where it stopped. Then every checkpoint is
scored by ``egonemo evaluate`` (known locations, new locations of trained families, held-out
families; floor and ceiling rows) and the table, mean (std over seeds), is printed as Markdown
and written with the per-run rows to ``DIR/ablation.csv``.
"""

from __future__ import annotations

import argparse
import csv
import shutil
import statistics
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

from egonemo.config import load_config, save_config
from egonemo.demo import DEMO_MODEL
from egonemo.evaluate import CEILING, FLOOR, EvaluateConfig, SplitScore, evaluate
from egonemo.model.presets import PRESET_NAMES
from egonemo.train.run import TrainConfig, resolve_train_config

SPLITS = ("test_known", "test_unknown_locations", "test_unknown_families")
COLUMNS = (("nll", "NLL"), ("nll_fixed_heading", "20°"), ("nll_moving", "moving"))


def run_one(
    cache: Path, out: Path, preset: str, input_kind: str, seed: int, args: argparse.Namespace
) -> Path:
    """Train one variant (or reuse a finished run of the same config); returns best.ckpt."""
    run_dir = out / "runs" / f"{preset}-{input_kind}-s{seed}"
    cfg = resolve_train_config(
        preset,
        input_kind,
        None,
        [
            *DEMO_MODEL,
            f"experiment.seed={seed}",
            f"experiment.optim.epochs={args.epochs}",
            f"run.data={cache}",
            f"run.out={run_dir}",
            "run.val_sequences=2",
            "run.progress_bar=false",
            *args.set,
        ],
    )
    for other in args.reuse:  # a finished run elsewhere (the demo's) with the same experiment
        done = Path(other) / "checkpoints" / "best.ckpt"
        config = Path(other) / "config.yaml"
        if done.is_file() and config.is_file():
            theirs = load_config(TrainConfig, config)
            if theirs.experiment == cfg.experiment and theirs.run.data == cfg.run.data:
                print(f"{run_dir.name}: reusing {done} (same experiment and data)")
                return done
    best = run_dir / "checkpoints" / "best.ckpt"
    record = out / "configs" / f"{run_dir.name}.yaml"
    record.parent.mkdir(parents=True, exist_ok=True)
    # Compared as configs, not as text: a setting added since (with its default) changes
    # nothing that was trained.
    old = load_config(TrainConfig, record) if record.is_file() else None
    save_config(cfg, record)
    complete = run_dir / "COMPLETE"  # written once training returned: a killed run has none
    if (
        complete.is_file()
        and best.is_file()
        and old is not None
        and old.experiment == cfg.experiment
    ):
        print(f"{run_dir.name}: reusing {best}", flush=True)
        return best
    if run_dir.exists():  # an unfinished or outdated run: start it afresh
        shutil.rmtree(run_dir)
    start = time.perf_counter()
    # Each run in its own process: memory is returned between runs (a long table in one
    # process grew by ~2 GB a run) and a failed run names itself.
    command = [sys.executable, "-m", "egonemo", "train", "--config", str(record)]
    if subprocess.run(command, stdout=subprocess.DEVNULL).returncode != 0 or not best.is_file():
        raise SystemExit(f"{run_dir.name}: training failed: {' '.join(command)}")
    complete.write_text(f"trained in {time.perf_counter() - start:.0f} s\n")
    print(f"{run_dir.name}: trained in {time.perf_counter() - start:.0f} s", flush=True)
    return best


def fmt(values: list[float]) -> str:
    if not values:
        return "–"
    if len(values) == 1:
        return f"{values[0]:.2f}"
    return f"{statistics.mean(values):.2f} ({statistics.stdev(values):.2f})"


def table(rows: list[SplitScore], names: dict[str, tuple[str, str]]) -> str:
    """Markdown: one line per variant (and floor / ceiling), three columns per split."""
    present = [s for s in SPLITS if any(r.split == s for r in rows)]
    values: dict[tuple[str, str, str], list[float]] = defaultdict(list)
    for r in rows:
        variant = " ".join(names.get(r.method, (r.method, "")))
        for key, _ in COLUMNS:
            values[(variant, r.split, key)].append(getattr(r, key))
        values[(variant, r.split, "gap")].append(r.gap_closed)
    variants = list(dict.fromkeys(" ".join(names.get(r.method, (r.method, ""))) for r in rows))
    head = (
        ["variant"]
        + [f"{s} {label}" for s in present for _, label in COLUMNS]
        + [f"{s} gap" for s in present]
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for v in variants:
        cells = [v]
        for s in present:
            for key, _ in COLUMNS:
                cells.append(fmt([x for x in values[(v, s, key)] if x == x]))
        for s in present:
            gaps = [x for x in values[(v, s, "gap")] if x == x]
            cells.append(f"{100 * statistics.mean(gaps):.0f}%" if gaps else "–")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cache", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument(
        "--all-seeds-for", nargs="*", default=["motion-gs-freq-pni", "motion"], metavar="PRESET"
    )
    parser.add_argument("--inputs", nargs="+", default=["points", "occupancy"])
    parser.add_argument("--epochs", type=int, default=5)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--scan-every", type=int, default=1)
    parser.add_argument(
        "--reuse",
        nargs="*",
        default=[],
        metavar="RUN",
        help="finished run folders (e.g. the demo's) to take a variant from when its "
        "experiment config and data are the same",
    )
    parser.add_argument(
        "--shard",
        default=None,
        metavar="K/N",
        help="train only runs K, K+N, K+2N... and stop (run N of them side by side, then once "
        "without --shard to score them all)",
    )
    args = parser.parse_args()
    start = time.perf_counter()
    runs = [
        (preset, input_kind, seed)
        for input_kind in args.inputs
        for preset in PRESET_NAMES
        for seed in (
            args.seeds
            if preset in args.all_seeds_for and input_kind == "points"
            else args.seeds[:1]
        )
    ]
    if args.shard:
        k, n = (int(v) for v in args.shard.split("/"))
        for preset, input_kind, seed in runs[k::n]:
            run_one(args.cache, args.out, preset, input_kind, seed, args)
        print(f"shard {args.shard} done in {time.perf_counter() - start:.0f} s")
        return
    checkpoints: list[str] = []
    names: dict[str, tuple[str, str]] = {}
    for preset, input_kind, seed in runs:
        best = run_one(args.cache, args.out, preset, input_kind, seed, args)
        checkpoints.append(str(best))
        names[f"{preset}-{input_kind}-s{seed}"] = (preset, input_kind)
    rows = evaluate(
        EvaluateConfig(
            checkpoints=tuple(checkpoints),
            data=str(args.cache),
            splits=SPLITS,
            reference=False,
            names=tuple(names),
            scan_every=args.scan_every,
        ),
        progress=False,
    )
    with open(args.out / "ablation.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            ["method", "split", "nll", "nll_20deg", "nll_moving", "gap_closed", "scans"]
        )
        for r in rows:
            writer.writerow(
                [
                    r.method,
                    r.split,
                    r.nll,
                    r.nll_fixed_heading,
                    r.nll_moving,
                    r.gap_closed,
                    r.num_scans,
                ]
            )
    names[FLOOR], names[CEILING] = (FLOOR, ""), (CEILING, "")
    print(table(rows, names))
    print(f"\n{len(checkpoints)} runs, {time.perf_counter() - start:.0f} s in all")


if __name__ == "__main__":
    main()
