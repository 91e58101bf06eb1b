"""``egonemo export``: a checkpoint as ONNX graphs (verified against PyTorch with onnxruntime),
or as the slim weights file that a packaged model is.

``--format weights --out model.pt`` writes the inference checkpoint alone (weights, config,
seed, step; no optimiser state), loadable with ``weights_only=True``, and prints its SHA-256
(what :mod:`egonemo.pretrained` records for a packaged model).

``--out model.onnx`` writes ``model.encoder.onnx`` (scan → BEV features, frequency scores) and
``model.motion.onnx`` (BEV features, positions → mixture parameters); see :mod:`egonemo.export`.
"""

from __future__ import annotations

import argparse

from egonemo.errors import EgonemoError

#: Largest max abs difference between the graphs and PyTorch that the export accepts.
TOLERANCE = 1e-4


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser("export", help="export a checkpoint as ONNX graphs")
    parser.add_argument(
        "--checkpoint", required=True, metavar="C", help="trained checkpoint, or pretrained:NAME"
    )
    parser.add_argument(
        "--format",
        choices=("onnx", "weights"),
        default="onnx",
        help="onnx: two ONNX graphs; weights: the slim inference checkpoint (with its SHA-256)",
    )
    parser.add_argument(
        "--out", required=True, metavar="FILE", help="base name of the graphs, or the weights file"
    )
    parser.add_argument(
        "--no-latency", action="store_true", help="skip timing onnxruntime against PyTorch"
    )
    parser.add_argument(
        "--training-world",
        action="append",
        metavar="SIMULATE_YAML",
        help="with --format weights: record the training places of this synthetic world (an "
        "`egonemo simulate` config; repeatable) in place of the checkpoint's own record, for a "
        "checkpoint trained before training places were recorded (egonemo.provenance)",
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.format == "weights":
        return export_weights(args.checkpoint, args.out, args.training_world)
    if args.training_world:
        raise EgonemoError("--training-world goes with --format weights")
    try:
        import onnx  # noqa: F401
        import onnxruntime  # type: ignore[import-untyped]  # noqa: F401
    except ImportError as err:
        raise EgonemoError(
            f"egonemo export needs onnx and onnxruntime ({err.name} is missing): "
            "pip install 'egonemo[export]'"
        ) from err
    from egonemo.export import export_onnx, measure_latency, verify_export
    from egonemo.model.estimator import MoDEstimator
    from egonemo.pretrained import resolve_checkpoint

    checkpoint = resolve_checkpoint(args.checkpoint)
    if not checkpoint.exists():
        raise EgonemoError(f"checkpoint {checkpoint} does not exist")
    model = MoDEstimator.from_checkpoint(checkpoint, device="cpu").model
    paths = export_onnx(model, args.out)
    print(f"wrote {paths.encoder} and {paths.motion}")
    if model.cfg.canonical != "none":
        print(
            "note: this model reads scans in their canonical frame (model.canonical: "
            f"{model.cfg.canonical}): turn the points and query positions by "
            "egonemo.model.canonical.canonical_turn(points) before the graphs and subtract that "
            "turn from their mean headings (docs/model.md, 'A canonical frame')"
        )
    check = verify_export(model, paths)
    print(
        f"max abs difference to PyTorch (onnxruntime, random scans): bev {check.bev:.2e}, "
        f"frequency {check.frequency:.2e}, motion {check.motion:.2e}"
    )
    if check.max > TOLERANCE:
        raise EgonemoError(
            f"the ONNX graphs differ from PyTorch by {check.max:.2e} (> {TOLERANCE:g})"
        )
    if not args.no_latency:
        lat = measure_latency(model, paths)
        print(
            f"latency, one scan + 100 queries (median): PyTorch {1e3 * lat.torch_s:.1f} ms "
            f"(eager), {1e3 * lat.torch_optimized_s:.1f} ms (optimised), onnxruntime "
            f"{1e3 * lat.onnxruntime_s:.1f} ms"
        )
    return 0


def export_weights(checkpoint_arg: str, out: str, training_worlds: list[str] | None = None) -> int:
    """The slim checkpoint of ``checkpoint_arg`` (a training run's, too) at ``out``; with
    ``training_worlds`` (``egonemo simulate`` configs), their training places are recorded."""
    from pathlib import Path

    from egonemo.model.estimator import load_checkpoint, save_checkpoint
    from egonemo.model.network import EgoNeMo
    from egonemo.pretrained import resolve_checkpoint, sha256_of
    from egonemo.provenance import checkpoint_training_places, world_training_places

    source = resolve_checkpoint(checkpoint_arg)
    payload, config = load_checkpoint(source)
    places = checkpoint_training_places(payload, str(source))
    if training_worlds:
        places = sorted({key for world in training_worlds for key in world_training_places(world)})
    model = EgoNeMo(config.model)
    model.load_state_dict(payload["state_dict"], strict=True)  # read once, not twice
    target = Path(out)
    save_checkpoint(
        target,
        model,
        config,
        seed=payload["seed"],
        step=payload["step"],
        data_manifest_hash=payload.get("data_manifest_hash"),
        training_places=places,
    )
    size_mb = target.stat().st_size / 1e6
    print(f"wrote {target} ({size_mb:.2f} MB, step {payload['step']}): sha256 {sha256_of(target)}")
    if places is None:
        print("note: it records no training places (give --training-world to add them)")
    else:
        print(f"it records {len(places)} training places (egonemo.provenance)")
    return 0
