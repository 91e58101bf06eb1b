"""``egonemo plot <what>``: pictures. Each kind of plot is a sub-subcommand in ``PLOTS``."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path


def _register_scene(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "scene", help="bird's-eye view of a simulated scene: layout, tracks, one scan"
    )
    parser.add_argument("dataset", help="folder written by egonemo simulate")
    parser.add_argument("sequence", help="sequence name (see splits.yaml)")
    parser.add_argument(
        "--frame",
        type=int,
        default=0,
        help="frame to show; the nearest frame with a point cloud is used",
    )
    parser.add_argument("--out", default="scene.png", help="image file to write")
    parser.set_defaults(run=_run_scene)


def _run_scene(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from egonemo.config import atomic_write_bytes
    from egonemo.errors import EgonemoError
    from egonemo.sim.plot import draw_scene, read_scan_scene
    from egonemo.sim.writer import load_ground_truth

    dataset = Path(args.dataset)
    gt = load_ground_truth(dataset, args.sequence)
    n_frames = gt.robot_xy_yaw.shape[0]
    if not 0 <= args.frame < n_frames:
        raise EgonemoError(f"--frame {args.frame}: the sequence has frames 0..{n_frames - 1}")
    frame = int(gt.lidar_frames[np.argmin(np.abs(gt.lidar_frames - args.frame))])
    if frame != args.frame:
        print(f"frame {args.frame} has no point cloud; showing frame {frame}")
    points = read_scan_scene(dataset, gt, frame)
    span = gt.region_xy.max(axis=0) - gt.region_xy.min(axis=0) + 8.0
    fig, ax = plt.subplots(figsize=(12, float(np.clip(10 * span[1] / span[0] + 2.0, 4.5, 11))))
    draw_scene(ax, gt, frame, points)
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format=Path(args.out).suffix.lstrip(".") or "png", dpi=150)
    plt.close(fig)
    atomic_write_bytes(Path(args.out), buf.getvalue())
    print(f"wrote {args.out}")
    return 0


#: Plot kinds: name -> function registering its sub-subcommand. Add new plots here.
PLOTS: dict[str, Callable[[argparse._SubParsersAction[argparse.ArgumentParser]], None]] = {
    "scene": _register_scene,
}


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser("plot", help="draw pictures of datasets and results")
    kinds = parser.add_subparsers(dest="plot", required=True, metavar="PLOT")
    for add in PLOTS.values():
        add(kinds)
