"""Resuming a run: its own config, refused changes, current and kept checkpoints, a kill."""

from __future__ import annotations

import csv
import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from egonemo import cli
from egonemo.datasets import ensure_cache
from egonemo.errors import EgonemoError
from egonemo.train.run import (
    LAST_NAME,
    PREVIOUS_NAME,
    AtomicCheckpointIO,
    resolve_train_config,
    train,
)
from tests.data.jrdb_fixture import small_dataset
from tests.train.test_train import TINY

#: Two training sequences of 4 scans at batch size 2 (a third is held out): 4 steps an epoch.
STEPS_PER_EPOCH = 4


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A preprocessed cache of three small training sequences, outside every run folder."""
    root = tmp_path_factory.mktemp("jrdb")
    for name in ("seq-a_0", "seq-b_0", "seq-c_0"):
        small_dataset(root, name=name, split="train_dataset")
    return ensure_cache(root, tmp_path_factory.mktemp("cache"), scan_every=20, progress=False)


def _sets(*items: str) -> list[str]:
    return [arg for item in items for arg in ("--set", item)]


def _start(cache: Path, run: Path, *extra: str) -> int:
    """``egonemo train`` of a tiny 'motion' model (the CLI in this process)."""
    args = ["train", "--preset", "motion", "--data", str(cache), "--out", str(run)]
    return cli.main([*args, *_sets(*TINY), *extra])


def _snapshot(folder: Path) -> dict[str, tuple[str, int]]:
    """Every file below ``folder``: its content hash and modification time."""
    return {
        str(p.relative_to(folder)): (
            hashlib.sha256(p.read_bytes()).hexdigest(),
            p.stat().st_mtime_ns,
        )
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _step(path: Path) -> int:
    return int(torch.load(path, map_location="cpu", weights_only=True)["global_step"])


def _adam_steps(path: Path) -> set[int]:
    """The step counts AdamW keeps per parameter (one value when the state is continuous)."""
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    return {int(s["step"]) for s in ckpt["optimizer_states"][0]["state"].values()}


def _train_steps(metrics_csv: Path) -> list[int]:
    rows = csv.DictReader(metrics_csv.open())
    return [int(r["step"]) for r in rows if r.get("train/loss")]


@pytest.mark.parametrize("every_n_steps", [0, 3], ids=["epoch-ends-only", "every-3-steps"])
def test_last_checkpoint_is_the_end_and_the_previous_is_kept(
    cache: Path, tmp_path: Path, every_n_steps: int
) -> None:
    out = tmp_path / "run"
    cfg = resolve_train_config(
        "motion",
        "points",
        None,
        [
            *TINY,
            f"run.data={cache}",
            f"run.out={out}",
            "run.max_epochs=2",
            f"run.checkpoint_every_n_steps={every_n_steps}",
        ],
    )
    result = train(cfg)
    assert result.steps == 2 * STEPS_PER_EPOCH
    assert _step(result.last_checkpoint) == result.steps  # not the last multiple of 3 (6)
    # The last refresh replaced the one taken inside epoch 2 (step 6) or after epoch 1 (step 4).
    assert _step(out / "checkpoints" / PREVIOUS_NAME) == (6 if every_n_steps == 3 else 4)
    assert _adam_steps(result.last_checkpoint) == {result.steps}
    assert not list((out / "checkpoints").glob(".*"))  # no temporary file left behind


def test_checkpoint_io_writes_atomically_and_keeps_the_previous(tmp_path: Path) -> None:
    io = AtomicCheckpointIO()
    last = tmp_path / LAST_NAME
    io.save_checkpoint({"global_step": 1}, last)
    assert not (tmp_path / PREVIOUS_NAME).exists()
    io.save_checkpoint({"global_step": 2}, last)
    assert _step(last) == 2 and _step(tmp_path / PREVIOUS_NAME) == 1
    with pytest.raises(Exception, match="pickle"):
        io.save_checkpoint({"global_step": 3, "bad": lambda: 0}, last)  # fails while writing
    assert _step(last) == 2 and _step(tmp_path / PREVIOUS_NAME) == 1  # both untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == [LAST_NAME, PREVIOUS_NAME]


@pytest.fixture
def run(cache: Path, tmp_path: Path) -> Path:
    """A finished one-epoch run of the tiny 'motion' model."""
    out = tmp_path / "run"
    assert _start(cache, out, "--max-epochs", "1") == 0
    return out


def test_resume_alone_continues_with_the_runs_own_settings(
    run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    saved = (run / "config.yaml").read_text()
    # No --data, --preset or tiny widths: all of them come from RUN/config.yaml.
    assert cli.main(["train", "--out", str(run), "--resume", "--max-epochs", "2"]) == 0
    out = capsys.readouterr().out
    assert f"resuming {run / 'checkpoints' / LAST_NAME} at step {STEPS_PER_EPOCH}" in out
    assert f"trained 2 epochs, {2 * STEPS_PER_EPOCH} steps" in out
    assert _adam_steps(run / "checkpoints" / LAST_NAME) == {2 * STEPS_PER_EPOCH}
    # config.yaml records the extension and nothing else changed in it.
    now = (run / "config.yaml").read_text()
    assert now == saved.replace("max_epochs: 1", "max_epochs: 2")
    # Settings that agree with the saved ones may be repeated (here: the whole first command).
    again = ["train", "--preset", "motion", "--out", str(run), "--resume", *_sets(*TINY)]
    assert cli.main([*again, "--max-epochs", "3", "--workers", "0", "--devices", "1"]) == 0
    assert _step(run / "checkpoints" / LAST_NAME) == 3 * STEPS_PER_EPOCH


@pytest.mark.parametrize(
    "flags, named",
    [
        (["--preset", "motion-gs-freq-pni"], "--preset: 'motion' in the run, 'motion-gs-freq-pni'"),
        (["--input", "occupancy"], "--input: 'points' in the run, 'occupancy' given"),
        (["--set", "experiment.optim.lr=0.5"], "experiment.optim.lr: 0.001 in the run, 0.5 given"),
        (
            ["--set", "experiment.model.backbone.out_channels=16"],
            "experiment.model.backbone.out_channels: 8 in the run, 16 given",
        ),
        (["--seed", "7"], "experiment.seed: 0 in the run, 7 given"),
        (["--limit-scans", "3"], "run.limit_scans: None in the run, 3 given"),
        (["--set", "run.val_sequences=0"], "run.val_sequences: 1 in the run, 0 given"),
        (["--data", "elsewhere"], "run.data:"),
    ],
    ids=["preset", "input", "lr", "width", "seed", "limit-scans", "val-sequences", "data"],
)
def test_resume_refuses_other_settings_and_changes_nothing(
    run: Path, capsys: pytest.CaptureFixture[str], flags: list[str], named: str
) -> None:
    before = _snapshot(run)
    assert cli.main(["train", "--out", str(run), "--resume", *flags]) == 2
    err = capsys.readouterr().err
    assert named in err and "config.yaml" in err and "run.max_epochs" in err  # what may change
    assert _snapshot(run) == before


def test_resume_refuses_a_checkpoint_of_other_settings(
    run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # config.yaml edited by hand: the checkpoint is checked against it before anything runs.
    config = run / "config.yaml"
    config.write_text(config.read_text().replace("num_components: 3", "num_components: 2"))
    before = _snapshot(run)
    assert cli.main(["train", "--out", str(run), "--resume", "--max-epochs", "2"]) == 2
    err = capsys.readouterr().err
    assert f"{run / 'checkpoints' / LAST_NAME} was trained with other settings" in err
    assert (
        "experiment.model.motion_head.num_components: 3 in the checkpoint, 2 in config.yaml" in err
    )
    assert _snapshot(run) == before


def test_resume_without_a_run_names_what_is_missing(
    tmp_path: Path, run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["train", "--out", str(tmp_path / "none"), "--resume"]) == 2
    assert f"{tmp_path / 'none' / 'config.yaml'} does not exist" in capsys.readouterr().err
    assert not (tmp_path / "none").exists()
    for name in (LAST_NAME, PREVIOUS_NAME):
        (run / "checkpoints" / name).unlink(missing_ok=True)
    assert cli.main(["train", "--out", str(run), "--resume"]) == 2
    assert f"{run / 'checkpoints' / LAST_NAME} does not exist" in capsys.readouterr().err


def test_lightning_refusing_the_run_settings_is_a_named_error(
    cache: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert _start(cache, out, "--set", "run.accelerator=abacus") == 2
    err = capsys.readouterr().err
    assert "run.accelerator/devices/strategy/num_nodes:" in err and "abacus" in err
    assert not out.exists()


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def test_truncated_last_checkpoint_falls_back_to_the_previous(
    cache: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    assert _start(cache, run, "--max-epochs", "2", "--set", "run.checkpoint_every_n_steps=0") == 0
    checkpoints = run / "checkpoints"
    assert _step(checkpoints / PREVIOUS_NAME) == STEPS_PER_EPOCH
    _truncate(checkpoints / LAST_NAME)
    assert cli.main(["train", "--out", str(run), "--resume", "--max-epochs", "3"]) == 0
    captured = capsys.readouterr()
    assert f"{checkpoints / LAST_NAME} cannot be read as a checkpoint" in captured.err
    assert f"resuming {checkpoints / PREVIOUS_NAME} at step {STEPS_PER_EPOCH}" in captured.out
    # Epochs 2 and 3 trained again from the end of epoch 1, with the optimiser's state.
    assert _step(checkpoints / LAST_NAME) == 3 * STEPS_PER_EPOCH
    assert _adam_steps(checkpoints / LAST_NAME) == {3 * STEPS_PER_EPOCH}
    assert (checkpoints / f"{LAST_NAME}.unreadable").is_file()  # moved aside, not rotated in
    assert _step(checkpoints / PREVIOUS_NAME) == 2 * STEPS_PER_EPOCH


def test_truncated_last_checkpoint_without_previous_is_a_named_error(
    run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    checkpoints = run / "checkpoints"
    (checkpoints / PREVIOUS_NAME).unlink(missing_ok=True)
    _truncate(checkpoints / LAST_NAME)
    before = _snapshot(run)
    assert cli.main(["train", "--out", str(run), "--resume", "--max-epochs", "2"]) == 2
    err = capsys.readouterr().err
    assert f"{checkpoints / LAST_NAME} cannot be read as a checkpoint" in err
    assert f"no {PREVIOUS_NAME} to fall back to" in err and "Traceback" not in err
    assert _snapshot(run) == before
    with pytest.raises(EgonemoError, match="already holds a run"):  # nor is it started anew
        train(resolve_train_config("motion", "points", None, [f"run.out={run}", *TINY]))


def _rows_so_far(metrics_csv: Path) -> int:
    """Training rows a running process has logged (0 while the file is missing or rewritten)."""
    try:
        return len(_train_steps(metrics_csv))
    except (OSError, ValueError, TypeError, csv.Error):
        return 0


@pytest.mark.slow
def test_killed_run_resumes_its_step_optimiser_and_logs(cache: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "egonemo", "train"]
    stderr = tmp_path / "first.err"
    with stderr.open("w") as err:
        first = subprocess.Popen(
            [
                *command,
                *("--preset", "motion", "--data", str(cache), "--out", str(run)),
                *("--max-epochs", "1000", *_sets(*TINY, "run.checkpoint_every_n_steps=1")),
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
    metrics = run / "logs" / "csv" / "version_0" / "metrics.csv"
    deadline = time.monotonic() + 60
    try:
        # Three logged steps: each logs after its checkpoint, so last.ckpt is at step >= 3.
        while _rows_so_far(metrics) < 3:
            assert first.poll() is None, stderr.read_text()[-3000:]
            assert time.monotonic() < deadline, "no steps logged in 60 s"
            time.sleep(0.02)
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    last = run / "checkpoints" / LAST_NAME
    killed_at = _step(last)
    assert killed_at >= 3 and _adam_steps(last) == {killed_at}
    epochs = killed_at // STEPS_PER_EPOCH + 2  # at least one more full epoch
    subprocess.run(
        [*command, "--out", str(run), "--resume", "--max-epochs", str(epochs)],
        env=env,
        check=True,
        capture_output=True,
    )
    end = epochs * STEPS_PER_EPOCH
    # The step and AdamW's own count go on from the checkpoint's: the optimiser state was
    # restored (a fresh one would count end - killed_at steps).
    assert _step(last) == end and _adam_steps(last) == {end}
    # The killed run's log is kept (up to its checkpoint; the row of the checkpointed step is
    # written just after the checkpoint, so a kill in between loses it), and the resumed run
    # logs the steps after the checkpoint in a new version.
    logs = run / "logs" / "csv"
    before, after = (_train_steps(logs / v / "metrics.csv") for v in ("version_0", "version_1"))
    assert before[: killed_at - 1] == list(range(killed_at - 1))
    assert after == list(range(killed_at, end))
    for version in ("version_0", "version_1"):
        assert list((run / "logs" / "tensorboard" / version).glob("events.out.tfevents.*"))
