"""The main job: the whole method, end to end, on a synthetic world, written up as a report.

Stages (each prints its name, elapsed time and progress bars):

1. simulate a multi-location world in the JRDB format (training locations, new sequences at
   some of them for the known-location test, and at least three held-out locations of
   different families for the unknown-location test);
2. preprocess it into scan records;
3. train the paper's "Ours" (``motion-gs-freq-pni``) and the ``motion`` baseline;
4. score both and the position-agnostic reference with the paper's NLLs on both test splits;
5. predict trajectories on the unknown locations with EgoNeMo-HMP, CLiFF-LHMP and constant
   velocity;
6. write ``report.md`` and a self-contained ``report.html`` with tables, the paper's figures
   for every unknown location, training curves, the resolved configs and the commands that
   reproduce every number.

Everything goes through the same functions as the CLI commands, with configs written to
``<out>/configs/``, so the report's commands reproduce its numbers. Models are narrower than
the paper's and train for few epochs so that the demo fits on a 2-core laptop; the report
says so. A rerun reuses the world and the cache when their configs are unchanged.
"""

from __future__ import annotations

import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from egonemo.config import config_hash, load_config, save_config
from egonemo.errors import EgonemoError

if TYPE_CHECKING:
    from egonemo.sim.world import SimulateConfig


@dataclass(frozen=True)
class DemoConfig:
    """Settings of ``egonemo demo``."""

    out: str = "demo_out"
    """Folder for the world, the cache, the runs and the report."""
    quick: bool = False
    """A smaller world and shorter training (about 3 minutes instead of 14 on 2 cores)."""
    seed: int = 1
    """Seed of the world, the training and the stochastic baseline (not 0, the packaged
    models' training world, so that ``pretrained:egonemo-synth`` can be scored on the demo's
    world)."""
    workers: int = 2
    """Processes for simulating and preprocessing."""
    epochs: int | None = None
    """Training epochs per model (default: 8, the quick demo 5)."""
    device: str = "auto"
    """Device for estimation: auto, cpu, cuda."""
    rotations: int = 1
    """Test-time turns of each scan whose maps are averaged, in the scores, the trajectories
    and the figures (1: the paper's single reading; docs/model.md, "Test-time rotations")."""

    def __post_init__(self) -> None:
        from egonemo.model.ensemble import rotation_angles

        rotation_angles(self.rotations)  # an integer >= 1, or ValueError


class DemoProfile(NamedTuple):
    """The sizes a demo run uses."""

    locations: int
    sequences_per_location: int
    duration_s: float
    azimuth_step_deg: float
    max_walkers: int
    epochs: int
    horizons: tuple[int, ...]


# Locations take the families in turn. The quick world keeps to six families (two locations
# each) so that both kinds of unknown place exist in it: cafe and doorway are held out
# whole, and one more location of a trained family is new. The full world has every family at
# 80 places (5–6 each): cafe and doorway are held out whole, a fifth of the other places are
# new, and the rest train. Many short sequences at many places beat few long ones:
# generalising to a new layout needs many layouts to learn from (a model of 16 places
# memorises them).
QUICK_FAMILIES = ("corridor", "junction", "lobby", "cafe", "plaza", "doorway")
QUICK = DemoProfile(12, 2, 16.0, 0.4, 30, 5, (6, 12))
FULL = DemoProfile(80, 2, 16.0, 0.2986, 45, 8, (12, 24))

#: Narrower than the paper's network (documented in the report) so training fits on a CPU: a
#: 4-block backbone down to stride 8 (9 m receptive field, fewer FLOPs than 3 blocks of 2
#: convs) that runs at 0.4 m (``output_stride=2``: 3.4× fewer FLOPs, the same accuracy at
#: the same steps, so 2–3× the steps in the same time), bfloat16 convolutions where the CPU
#: multiplies bfloat16 natively (``precision: auto``), and the training recipe of docs/model.md
#: ("Learning heading"): vector headings, the auxiliary heading loss, warm-up and cosine decay.
DEMO_MODEL = (
    "experiment.model.pillars.channels=32",
    "experiment.model.backbone.block_channels=[32, 64, 64, 64]",
    "experiment.model.backbone.block_layers=[1, 2, 2, 2]",
    "experiment.model.backbone.output_stride=2",
    "experiment.model.backbone.up_channels=16",
    "experiment.model.backbone.out_channels=32",
    "experiment.model.frequency_head.channels=[32, 32, 32]",
    "experiment.model.pillars.bn_momentum=0.1",
    "experiment.model.backbone.bn_momentum=0.1",
    "experiment.model.precision=auto",
    "experiment.model.motion_head.heading=vector",
    "experiment.model.motion_head.heading_aux_bins=8",
    "experiment.loss.heading_aux_weight=1.0",
    "experiment.optim.lr=0.005",
    "experiment.optim.schedule=cosine",
    "experiment.optim.warmup_steps=100",
)

MODELS = {"ours": "motion-gs-freq-pni", "motion": "motion"}
"""Run name → preset trained by the demo."""


class Stage:
    """Prints numbered stage headers with the time since the demo started."""

    def __init__(self, total: int) -> None:
        self.total, self.index, self.start = total, 0, time.perf_counter()

    def __call__(self, name: str) -> None:
        self.index += 1
        elapsed = time.perf_counter() - self.start
        print(f"\n=== [{self.index}/{self.total}] {name}  (t = {elapsed:.0f} s)", flush=True)

    def elapsed_s(self) -> float:
        return time.perf_counter() - self.start


def _write_if_changed(path: Path, cfg: Any) -> bool:
    """Save ``cfg``; True when it differs from what ``path`` held (the stage must rerun)."""
    old = path.read_text() if path.is_file() else None
    save_config(cfg, path)
    return old != path.read_text()


def demo_world(cfg: DemoConfig, profile: DemoProfile, data: Path) -> SimulateConfig:
    """The config of the demo's synthetic world, written to ``data``."""
    from egonemo.sim.world import SimulateConfig

    return load_config(
        SimulateConfig,
        overrides=[
            f"out={data}",
            f"locations={profile.locations}",
            f"sequences_per_location={profile.sequences_per_location}",
            f"duration_s={profile.duration_s}",
            f"seed={cfg.seed}",
            f"workers={cfg.workers}",
            f"splits.test_unknown_fraction={0.3 if cfg.quick else 0.2}",
            f"lidar.azimuth_step_deg={profile.azimuth_step_deg}",
            f"crowd.max_walkers={profile.max_walkers}",
            # waves start within the (short) sequences
            f"crowd.bursts.start_range_s=[0.0, {max(profile.duration_s - 10.0, 1.0)}]",
            *([f"families=[{', '.join(QUICK_FAMILIES)}]"] if cfg.quick else []),
        ],
    )


def simulate_world(cfg: DemoConfig, profile: DemoProfile, out: Path) -> tuple[Path, Any]:
    """Stage 1: the synthetic world (reused when its config is unchanged)."""
    from egonemo.sim.world import simulate_dataset

    data = out / "data"
    sim_cfg = demo_world(cfg, profile, data)
    changed = _write_if_changed(out / "configs" / "simulate.yaml", sim_cfg)
    done = data / ".egonemo-complete"
    if not changed and done.is_file() and done.read_text() == config_hash(sim_cfg):
        print(f"world at {data} is current; reusing it")
        return data, sim_cfg
    from tqdm import tqdm

    from egonemo.sim.world import plan_dataset

    specs, _ = plan_dataset(sim_cfg)
    # Resumes an interrupted world; one made with other settings is replaced (force).
    with tqdm(total=len(specs), desc="simulate", unit="seq") as bar:
        simulate_dataset(sim_cfg, progress=lambda _stats: bar.update(1), force=True)
    done.write_text(config_hash(sim_cfg))
    return data, sim_cfg


def train_models(cfg: DemoConfig, profile: DemoProfile, out: Path, cache: Path) -> dict[str, Path]:
    """Stage 3: train each preset of :data:`MODELS` (reused when config and data are current)."""
    from egonemo.train.run import resolve_train_config, train

    epochs = cfg.epochs or profile.epochs
    checkpoints = {}
    for name, preset_name in MODELS.items():
        run_dir = out / "runs" / name
        train_cfg = resolve_train_config(
            preset_name,
            "points",
            None,
            [
                *DEMO_MODEL,
                f"experiment.seed={cfg.seed}",
                f"experiment.optim.epochs={epochs}",
                f"run.data={cache}",
                f"run.out={run_dir}",
                "run.val_sequences=2",
                "run.checkpoint_every_n_steps=50",
            ],
        )
        config_file = out / "configs" / f"train-{name}.yaml"
        changed = _write_if_changed(config_file, train_cfg)
        # The demo scores the run's final weights (the end of the cosine decay), not best.ckpt:
        # its 2 held-out sequences swing the validation NLL by ±0.1 nat from epoch to epoch,
        # more than the model gains over several epochs (docs/model.md, "Which checkpoint").
        final = run_dir / "checkpoints" / "last.ckpt"
        stamp = run_dir / ".demo-complete"  # written once the training finished
        if not changed and final.is_file() and stamp.is_file():
            print(f"{name}: {final} is current; reusing it")
        else:
            if run_dir.exists():
                shutil.rmtree(run_dir)
            print(f"training {name} ({preset_name}), {epochs} epochs")
            result = train(train_cfg)
            if result.last_checkpoint != final or not final.is_file():
                raise EgonemoError(f"training {name} wrote no final checkpoint {final}")
            stamp.write_text(f"{result.steps} steps\n")
        checkpoints[name] = final
    return checkpoints


class PredictionSet(NamedTuple):
    """Trajectory prediction on one part of the unknown test split."""

    results: list[Any]
    """An ``EvaluationResult`` per method."""
    pooled: Any
    """The ``PooledWindows`` predicted."""
    sequences: list[Any]
    """The sequences they come from."""


#: Title of each part of the unknown split → its ``egonemo predict --split`` name.
PREDICT_SPLITS = {
    "locations of held-out families": "unknown-families",
    "new locations of trained families": "unknown-locations",
}


class DemoResult(NamedTuple):
    report_html: Path
    report_md: Path
    nll_rows: list[Any]
    predictions: dict[str, PredictionSet]


def _open_parts(data: Path) -> dict[str, list[Any]]:
    """The sequences of each part of the unknown split; the whole split if a world has none."""
    from egonemo.commands.predict import SPLIT_NAMES
    from egonemo.predict.on_dataset import open_split

    parts: dict[str, list[Any]] = {}
    for title, split in PREDICT_SPLITS.items():
        try:
            parts[title] = list(open_split(data, SPLIT_NAMES[split]))
        except EgonemoError:
            continue  # a world too small to have this part
    return parts or {"unknown locations": list(open_split(data, "test_unknown"))}


def run_demo(cfg: DemoConfig) -> DemoResult:
    """All six stages; returns where the report is and the numbers in it."""
    import torch

    from egonemo.data.splits import UNKNOWN_PARTS
    from egonemo.datasets import ensure_cache
    from egonemo.evaluate import EvaluateConfig, evaluate
    from egonemo.model.estimator import MoDEstimator
    from egonemo.predict.evaluate import MethodConfig
    from egonemo.predict.on_dataset import predict_on_sequences
    from egonemo.predict.tracks import WindowConfig

    torch.manual_seed(cfg.seed)
    profile = QUICK if cfg.quick else FULL
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    stage = Stage(6)

    stage("simulate a synthetic world (JRDB format)")
    data, sim_cfg = simulate_world(cfg, profile, out)

    stage("preprocess into scan records")
    cache = ensure_cache(data, out / "cache", workers=cfg.workers)

    stage("train Ours (motion-gs-freq-pni) and the Motion baseline")
    checkpoints = train_models(cfg, profile, out, cache)

    stage("evaluate: the paper's NLLs on known and unknown locations")
    # The two parts of test_unknown, not the pooled split as well (every unknown scan once),
    # and every second scan: the scoring then takes about a minute, not three.
    eval_cfg = EvaluateConfig(
        checkpoints=tuple(str(p) for p in checkpoints.values()),
        names=tuple(checkpoints),
        data=str(cache),
        splits=("test_known", *UNKNOWN_PARTS),
        scan_every=2,
        device=cfg.device,
        rotations=cfg.rotations,
        seed=cfg.seed,
    )
    save_config(eval_cfg, out / "configs" / "evaluate.yaml")
    nll_rows = evaluate(eval_cfg)

    stage("predict trajectories on the unknown locations")
    windows = WindowConfig(future_steps=max(profile.horizons))
    method = MethodConfig()
    estimator = MoDEstimator.from_checkpoint(
        checkpoints["ours"], device=cfg.device, rotations=cfg.rotations
    )
    predictions: dict[str, PredictionSet] = {}
    for title, sequences in _open_parts(data).items():
        results, pooled = predict_on_sequences(
            sequences,
            ["hmp", "cliff-lhmp", "cvm"],
            profile.horizons,
            field_of_scan=estimator.estimate,
            windows=windows,
            method=method,
        )
        predictions[title] = PredictionSet(results, pooled, sequences)

    stage("write the report")
    from egonemo.demo_report import write_report

    md, page = write_report(
        out=out,
        cfg=cfg,
        profile=profile,
        sim_cfg=sim_cfg,
        data=data,
        cache=cache,
        checkpoints=checkpoints,
        nll_rows=nll_rows,
        predictions_by_part=predictions,
        elapsed_s=stage.elapsed_s(),
    )
    return DemoResult(page, md, nll_rows, predictions)


def summary_lines(result: DemoResult) -> list[str]:
    """The key numbers the demo prints at the end."""
    from egonemo.evaluate import format_table

    lines = ["NLL (nats, lower is better; mean over scans):", format_table(result.nll_rows)]
    for title, prediction in result.predictions.items():
        lines.append(f"ADE / FDE (m, best of k) on the {title}:")
        for res in prediction.results:
            s = res.summary
            parts = [
                f"T={h}: {s.ade_min[i]:.2f} / {s.fde_min[i]:.2f}"
                for i, h in enumerate(s.horizons)
                if not math.isnan(s.ade_min[i])
            ]
            lines.append(f"  {res.method:<12} " + "   ".join(parts))
    return lines
