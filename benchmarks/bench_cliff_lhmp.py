"""Latency of CLiFF-LHMP for one scene, torch backend against the numba fast path.

The scene and fields are :mod:`bench_predict`'s: straight walkers in a 12 m square; a cheap
nearest-cell ``GridField``, the MLP stand-in for EgoNeMo's per-query work, and EgoNeMo's own
``LidarMoDField`` (the paper-size network, random weights, CPU, with ``query_arrays``).
Reported: the median thread-CPU time per call, and the largest difference between the two
backends' positions for the same seed.

    PYTHONPATH=src python benchmarks/bench_cliff_lhmp.py [--pedestrians 50] [--k 20] [--horizon 12]
"""

from __future__ import annotations

import argparse
import platform

import numpy as np
import torch

from bench_predict import MLPField, egonemo_field, grid_field, median_ms, scene
from egonemo.predict.baselines import CliffLHMPConfig, cliff_lhmp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--pedestrians", type=int, default=50)
    parser.add_argument("--k", type=int, default=20)
    parser.add_argument("--horizon", type=int, default=12)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    dt_s, horizon, k = 0.333, args.horizon, args.k
    obs = scene(args.pedestrians, dt_s=dt_s)
    fields = {
        "GridField": grid_field(),
        "MLP stand-in field": MLPField(),
        "EgoNeMo's LidarMoDField": egonemo_field(),
    }
    print(
        f"# {platform.processor() or platform.machine()}, torch {torch.__version__}, "
        f"{torch.get_num_threads()} thread(s); P={args.pedestrians} k={k} H={horizon}; "
        f"median of {args.runs} runs, thread CPU time"
    )
    with torch.inference_mode():
        for name, field in fields.items():
            out = {}
            for backend in ("torch", "numba"):

                def call(f: object = field, backend: str = backend) -> torch.Tensor:
                    cfg = CliffLHMPConfig(backend=backend)  # type: ignore[arg-type]
                    return cliff_lhmp(f, obs, dt_s, horizon, k, cfg)  # type: ignore[arg-type]

                out[backend] = call().numpy()
                print(f"CLiFF-LHMP, {name:24s} {backend:6s} {median_ms(call, args.runs):8.3f} ms")
            diff = np.nanmax(np.abs(out["torch"] - out["numba"]))
            print(f"  max |torch - numba| position difference, same seed: {diff:.2e} m")


if __name__ == "__main__":
    main()
