from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from egonemo.cli import main
from egonemo.export import export_onnx, export_paths, verify_export
from egonemo.model.estimator import save_checkpoint
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import EgoNeMoConfig


def _trained_looking(model: EgoNeMo) -> EgoNeMo:
    """Non-trivial BatchNorm statistics, so that eval-mode normalisation is exercised."""
    with torch.no_grad():
        for module in model.modules():
            if isinstance(module, torch.nn.modules.batchnorm._BatchNorm):
                assert module.running_mean is not None and module.running_var is not None
                module.running_mean.uniform_(-0.2, 0.2)
                module.running_var.uniform_(0.5, 2.0)
    return model.eval()


@pytest.fixture
def exported(tmp_path: Path, make_config: Callable[..., EgoNeMoConfig]) -> tuple[EgoNeMo, Path]:
    model = _trained_looking(EgoNeMo(make_config("motion-gs-freq-pni").model))
    out = tmp_path / "model.onnx"
    export_onnx(model, out)
    return model, out


def test_onnx_graphs_match_pytorch(exported: tuple[EgoNeMo, Path]) -> None:
    model, out = exported
    paths = export_paths(out)
    for path in paths:
        onnx.checker.check_model(str(path))
    check = verify_export(model, paths, num_scans=3, num_points=(1, 700, 4000))
    assert check.bev <= 1e-4 and check.frequency <= 1e-4 and check.motion <= 1e-4


def test_dropped_points_do_not_change_the_features(exported: tuple[EgoNeMo, Path]) -> None:
    # Points outside the crop, the z range or non-finite go to the discard pillar: the
    # features equal those of the scan without them.
    _, out = exported
    session = ort.InferenceSession(str(export_paths(out).encoder))
    rng = np.random.default_rng(0)
    inside = (rng.uniform(-1, 1, (300, 4)) * [9, 9, 1, 1]).astype(np.float32)
    outside = np.array(
        [[10.0, 0, 0, 1], [0, -10.5, 0, 1], [1, 1, 9.0, 1], [1, 1, -9.0, 1], [np.inf, 1, 0, 1]],
        dtype=np.float32,
    )
    clean = session.run(None, {"points": inside})
    mixed = session.run(None, {"points": np.concatenate([outside[:2], inside, outside[2:]])})
    for a, b in zip(clean, mixed, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_motion_graph_shapes_follow_the_queries(exported: tuple[EgoNeMo, Path]) -> None:
    model, out = exported
    paths = export_paths(out)
    enc, mot = ort.InferenceSession(str(paths.encoder)), ort.InferenceSession(str(paths.motion))
    bev, freq = enc.run(None, {"points": np.zeros((5, 4), np.float32)})
    n, k = model.grid.num_cells, model.num_components
    assert bev.shape == (1, model.feature_channels, n, n) and freq.shape == (n, n)
    for m in (1, 37):
        raw, log_w, *rest = mot.run(None, {"bev": bev, "xy": np.zeros((m, 2), np.float32)})
        assert raw.shape == (m, 6 * k) and all(r.shape == (m, k) for r in [log_w, *rest])
        np.testing.assert_allclose(np.exp(log_w).sum(1), 1.0, atol=1e-5)


def test_cli_exports_and_verifies(
    tmp_path: Path, make_config: Callable[..., EgoNeMoConfig], capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = make_config("motion-gs-freq-pni")
    ckpt = tmp_path / "model.ckpt"
    save_checkpoint(ckpt, EgoNeMo(cfg.model), cfg, seed=0, step=0)
    out = tmp_path / "onnx" / "model.onnx"
    args = ["export", "--checkpoint", str(ckpt), "--format", "onnx", "--out", str(out)]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "max abs difference" in printed and "onnxruntime" in printed and "latency" in printed
    assert (tmp_path / "onnx" / "model.encoder.onnx").exists()
    assert (tmp_path / "onnx" / "model.motion.onnx").exists()
    assert main(["export", "--checkpoint", "no.ckpt", "--out", str(out)]) == 2
    assert "no.ckpt does not exist" in capsys.readouterr().err


def test_lean_model_exports(tmp_path: Path, make_config: Callable[..., EgoNeMoConfig]) -> None:
    # output_stride = 2: the bilinear upsampling and the pooled frequency head in the graph.
    cfg = make_config("motion-gs-freq-pni").model
    lean = dataclasses.replace(cfg, backbone=dataclasses.replace(cfg.backbone, output_stride=2))
    model = _trained_looking(EgoNeMo(lean))
    out = tmp_path / "lean.onnx"
    check = verify_export(model, export_onnx(model, out), num_scans=2, num_points=(300, 2000))
    assert check.bev <= 1e-4 and check.frequency <= 1e-4 and check.motion <= 1e-4


def test_packaged_model_exports(tmp_path: Path) -> None:
    # trained weights, not a random init: the graphs must still agree to 1e-4
    from egonemo import MoDEstimator

    model = MoDEstimator.pretrained(device="cpu").model
    paths = export_onnx(model, tmp_path / "synth.onnx")
    check = verify_export(model, paths, num_scans=2, num_points=(2000, 30000))
    assert check.bev <= 1e-4 and check.frequency <= 1e-4 and check.motion <= 1e-4
