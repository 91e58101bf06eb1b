"""``egonemo train``: train an EgoNeMo preset on a dataset or a preprocess cache."""

from __future__ import annotations

import argparse

from egonemo.commands._common import add_config_arguments, print_config

DEFAULT_PRESET = "motion-gs-freq-pni"
DEFAULT_INPUT = "points"


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "train",
        help="train a model (a preset of the paper) with Lightning",
        description="Train EgoNeMo. --data is a raw dataset (JRDB layout, e.g. from "
        "`egonemo simulate`; preprocessed into OUT/cache first) or a preprocess cache.",
    )
    parser.add_argument(
        "--preset",
        help="motion, motion-freq, motion-gs-freq, motion-gs-freq-pu or motion-gs-freq-pni "
        "(the paper's 'Ours', the default)",
    )
    parser.add_argument("--input", choices=("points", "occupancy"), help=f"default {DEFAULT_INPUT}")
    parser.add_argument("--data", dest="run_data", metavar="DIR", help="dataset or cache folder")
    parser.add_argument("--out", dest="run_out", metavar="RUN_DIR", help="run folder")
    parser.add_argument("--seed", dest="experiment_seed", type=int, help="random seed")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue RUN_DIR's last.ckpt with RUN_DIR/config.yaml; settings given must agree "
        "with it, except how long (--max-epochs) and on what hardware",
    )
    parser.add_argument(
        "--init-from",
        dest="run_init_from",
        metavar="CKPT",
        help="fine-tune: start from this checkpoint's weights (or pretrained:egonemo-synth); "
        "its network settings must be the run's (e.g. --config configs/pretrained-canonical.yaml)",
    )
    parser.add_argument("--max-epochs", dest="run_max_epochs", type=int)
    parser.add_argument("--limit-scans", dest="run_limit_scans", type=int)
    parser.add_argument("--workers", dest="run_workers", type=int, help="DataLoader workers")
    parser.add_argument("--devices", dest="run_devices", help="auto, a count or a list (0,1)")
    parser.add_argument("--strategy", dest="run_strategy", help="auto, ddp, ...")
    parser.add_argument("--num-nodes", dest="run_num_nodes", type=int)
    add_config_arguments(parser)
    parser.set_defaults(run=run)


_FLAGS = {
    "run_data": "run.data",
    "run_out": "run.out",
    "experiment_seed": "experiment.seed",
    "run_init_from": "run.init_from",
    "run_max_epochs": "run.max_epochs",
    "run_limit_scans": "run.limit_scans",
    "run_workers": "run.workers",
    "run_devices": "run.devices",
    "run_strategy": "run.strategy",
    "run_num_nodes": "run.num_nodes",
}


def run(args: argparse.Namespace) -> int:
    from egonemo.errors import EgonemoError
    from egonemo.train.run import resolve_resume_config, resolve_train_config, train

    overrides = [
        *(
            f"{key}={getattr(args, dest)}"
            for dest, key in _FLAGS.items()
            if getattr(args, dest) is not None
        ),
        *args.overrides,
    ]
    preset_name, input_kind = args.preset or DEFAULT_PRESET, args.input or DEFAULT_INPUT
    try:
        cfg = resolve_train_config(preset_name, input_kind, args.config, overrides)
        if args.resume:
            # The run folder as a new run would resolve it; then that run's own settings.
            cfg = resolve_resume_config(
                cfg.run.out, args.preset, args.input, args.config, overrides
            )
    except EgonemoError:
        raise
    except ValueError as err:  # an unknown preset, named with the choices
        raise EgonemoError(str(err)) from err
    print_config(cfg, args)
    result = train(cfg, resume=args.resume)
    best = "none" if result.best_val_nll is None else f"{result.best_val_nll:.3f}"
    print(f"trained {result.epochs} epochs, {result.steps} steps; best moving sanity NLL {best}")
    print(f"best checkpoint: {result.best_checkpoint}")
    print(f"last checkpoint: {result.last_checkpoint}")
    return 0
