"""Fuzz the dataset readers for longer than the test suite does, and count what happened.

The properties are those of ``tests/data/test_fuzz_readers.py`` (see
``tests/data/fuzz_targets.py``): every input gives a valid result or an EgonemoError that names
the file in one line. For each reader and kind of input (bytes, any JSON value, shaped or
perturbed documents, mutated files...) this prints how many inputs were tried, how many read as
valid, how many were rejected with a named error, and the failure if one was found (the run goes
on with the next; the exit status is 1 if any failed).

    NUMBA_NUM_THREADS=1 python benchmarks/fuzz_readers.py --examples 20000
    python benchmarks/fuzz_readers.py --examples 2000 --targets pcd,cliff_csv --seed 3
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import traceback
from collections import Counter
from pathlib import Path

from hypothesis import HealthCheck, Phase, given, seed, settings

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # for tests.data.fuzz_targets

from tests.data.fuzz_targets import TARGETS, Target, run_target


def fuzz(
    target: Target, kind: str, examples: int, rng_seed: int | None, deadline_s: float
) -> tuple[Counter[str], float, str | None]:
    """Run one target on one kind of input; ``(counts, seconds, failure text or None)``."""
    counts: Counter[str] = Counter()

    @settings(
        max_examples=examples,
        deadline=deadline_s * 1000,
        database=None,
        suppress_health_check=list(HealthCheck),
        phases=[Phase.generate, Phase.shrink],
        print_blob=False,
    )
    @given(data=target.inputs[kind])
    def prop(data: bytes) -> None:
        with tempfile.TemporaryDirectory() as folder:
            counts[run_target(target, data, Path(folder))] += 1

    if rng_seed is not None:
        prop = seed(rng_seed)(prop)
    start = time.perf_counter()
    failure: str | None = None
    try:
        prop()
    except Exception:  # a failing property: report it, go on with the next reader
        failure = traceback.format_exc(limit=3)
    return counts, time.perf_counter() - start, failure


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--examples", type=int, default=20000, help="inputs per reader and kind")
    names = ", ".join(t.name for t in TARGETS)
    parser.add_argument("--targets", default="", help=f"comma-separated subset of: {names}")
    parser.add_argument("--seed", type=int, default=None, help="hypothesis seed (random if unset)")
    parser.add_argument("--deadline-s", type=float, default=10.0, help="per-input time limit")
    args = parser.parse_args()
    wanted = {n for n in args.targets.split(",") if n}
    unknown = wanted - {t.name for t in TARGETS}
    if unknown:
        parser.error(f"unknown targets {sorted(unknown)}; choose from {names}")
    failed = []
    print(f"{'reader':<24} {'input':<10} {'tried':>6} {'valid':>6} {'error':>6} {'s':>6}  result")
    for target in TARGETS:
        if wanted and target.name not in wanted:
            continue
        for kind in target.inputs:
            counts, seconds, failure = fuzz(target, kind, args.examples, args.seed, args.deadline_s)
            print(
                f"{target.name:<24} {kind:<10} {sum(counts.values()):>6} {counts['ok']:>6} "
                f"{counts['error']:>6} {seconds:>6.1f}  {'ok' if failure is None else 'FAILED'}",
                flush=True,
            )
            if failure is not None:
                failed.append((f"{target.name} ({kind})", failure))
    for name, text in failed:
        print(f"\n--- {name} ---\n{text}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
