"""``egonemo info``: versions, compute devices and where data and caches go."""

from __future__ import annotations

import argparse
import platform


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser("info", help="show versions, devices and data/cache folders")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import importlib.util

    import numpy as np
    import torch

    from egonemo import __version__
    from egonemo.paths import cache_dir, data_dir

    if torch.cuda.is_available():
        names = ", ".join(torch.cuda.get_device_name(i) for i in range(torch.cuda.device_count()))
        device = f"cuda ({names})"
    elif getattr(torch.backends, "mps", None) and torch.backends.mps.is_available():
        device = "mps"
    else:
        device = f"cpu ({torch.get_num_threads()} threads)"
    numba_spec = importlib.util.find_spec("numba")
    if numba_spec is not None:
        import numba

        threads = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
        numba_line = f"{numba.__version__} ({threads} threads)"
    else:
        numba_line = "not installed (the numpy fallbacks are used)"
    rows = [
        ("egonemo", __version__),
        ("python", platform.python_version()),
        ("numpy", np.__version__),
        ("torch", f"{torch.__version__} (built for CUDA {torch.version.cuda or 'none'})"),
        ("device", device),
        ("numba", numba_line),
        ("data dir", f"{data_dir()}  (set EGONEMO_DATA_DIR to change)"),
        ("cache dir", f"{cache_dir()}  (set EGONEMO_CACHE_DIR to change)"),
    ]
    from egonemo.pretrained import PRETRAINED, pretrained_dir

    for name, entry in PRETRAINED.items():
        found = "" if (pretrained_dir() / entry.file).is_file() else "  (file missing!)"
        rows.append(("model", f"pretrained:{name}: {entry.summary}{found}"))
    from egonemo.config import packaged_configs

    rows.append(("configs", f"{', '.join(packaged_configs())}  (--config NAME)"))
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    return 0
