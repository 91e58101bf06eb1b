"""A trained EgoNeMo as two ONNX graphs, checked against PyTorch with onnxruntime.

``export_onnx(model, "model.onnx")`` writes

- ``model.encoder.onnx``: ``points (N, 4)`` float32 (x, y, z, intensity in the base frame;
  N dynamic; pad a 3-column scan with a zero intensity) → ``bev (1, C, H, W)`` BEV features
  and, when the model has a frequency head, ``frequency (H, W)`` scores σ(q), indexed
  ``[iy, ix]``;
- ``model.motion.onnx``: ``bev (1, C, H, W)`` and ``xy (M, 2)`` base-frame positions (M
  dynamic) → ``raw (M, 6K)`` (the fields of :data:`egonemo.mixture.RAW_FIELDS` per component)
  and the mixture's parameters, each ``(M, K)``: ``log_weights``, ``mean_speed`` (m/s),
  ``mean_heading`` (rad, in [0, 2π)), ``std_speed`` (m/s), ``std_heading`` (rad), ``rho``.

The encoder graph re-states :class:`~egonemo.model.pillars.PillarEncoder`'s scatter with
fixed shapes: instead of dropping the points outside the crop, the z range or with a
non-finite value (a boolean mask, whose output length depends on the data), they are zeroed
and sent to one extra "discard" pillar that is cut off the canvas. The pillar max starts from
a zero canvas, which equals ``include_self=False`` because the features are ReLU outputs
(≥ 0) and empty pillars read 0. The graphs are float32 whatever ``model.precision`` says.

The graphs are the network only: a model with ``model.canonical: diagonal-walls`` reads a scan
turned into its canonical frame, so a caller turns points and query positions by
:func:`egonemo.model.canonical.canonical_turn` first and subtracts that turn from the mean
headings (``egonemo export`` says so).

Not exported: occupancy-input models and the geometry frame (their occupancy image takes a
floor quantile and Gaussian filters of the scan; :func:`export_onnx` raises for them).
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import time
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from egonemo.errors import EgonemoError
from egonemo.mixture import SWGMM
from egonemo.model.network import EgoNeMo
from egonemo.model.pillars import PillarEncoder

#: The ONNX opset written (18: ScatterElements with ``reduction="max"``).
OPSET = 18

MOTION_OUTPUTS = (
    "raw",
    "log_weights",
    "mean_speed",
    "mean_heading",
    "std_speed",
    "std_heading",
    "rho",
)
"""Output names of the motion graph, in order."""


class ExportPaths(NamedTuple):
    """The two graphs written for one ``--out``."""

    encoder: Path
    """Scan → BEV features (and frequency scores)."""
    motion: Path
    """BEV features and positions → mixture parameters."""


def export_paths(out: str | os.PathLike[str]) -> ExportPaths:
    """``model.onnx`` → ``model.encoder.onnx`` and ``model.motion.onnx`` beside it."""
    path = Path(out)
    stem = path.name.removesuffix(".onnx")
    return ExportPaths(
        path.with_name(f"{stem}.encoder.onnx"), path.with_name(f"{stem}.motion.onnx")
    )


class ScanEncoder(nn.Module):
    """One scan ``points (N, 4)`` → ``bev (1, C, H, W)`` [and ``frequency (H, W)``].

    The model's own layers with the pillar scatter written in fixed shapes (module docstring).
    """

    def __init__(self, model: EgoNeMo) -> None:
        super().__init__()
        check_exportable(model)
        assert model.pillars is not None
        self.pillars: PillarEncoder = model.pillars
        self.backbone = model.backbone
        self.frequency_head = model.frequency_head

    def forward(self, points: Tensor) -> tuple[Tensor, ...]:
        grid = self.pillars.grid
        n, cell_m, half_m = grid.num_cells, grid.cell_m, grid.half_extent_m
        z_lo, z_hi = self.pillars.z_range_m
        ij = torch.floor((points[:, :2] + half_m) / cell_m)  # (N, 2) float cell indices
        z = points[:, 2]
        keep = ((ij >= 0) & (ij < n)).all(dim=1) & (z >= z_lo) & (z < z_hi)
        keep = keep & torch.isfinite(points).all(dim=1)  # (N,)
        points = torch.where(keep[:, None], points, torch.zeros_like(points))
        ij = torch.where(keep[:, None], ij, torch.zeros_like(ij)).long()
        discard = n * n  # the extra pillar of the dropped points
        pillar = torch.where(keep, ij[:, 1] * n + ij[:, 0], torch.full_like(ij[:, 0], discard))
        xyz = points[:, :3]
        count = xyz.new_zeros(discard + 1).scatter_add(0, pillar, torch.ones_like(z))
        total = xyz.new_zeros(discard + 1, 3).scatter_add(0, pillar[:, None].expand(-1, 3), xyz)
        mean = total / count.clamp_min(1.0)[:, None]  # (H·W + 1, 3)
        centres = -half_m + (ij.to(xyz.dtype) + 0.5) * cell_m  # (N, 2)
        feats = torch.cat([points, xyz - mean[pillar], xyz[:, :2] - centres], dim=1)  # (N, 9)
        h = F.relu(self.pillars.normalized(feats))  # (N, C_p), eval mode: running statistics
        c = self.pillars.channels
        canvas = h.new_zeros(discard + 1, c).scatter_reduce(
            0, pillar[:, None].expand(-1, c), h, "amax", include_self=True
        )
        pseudo = canvas[:discard].reshape(1, n, n, c).permute(0, 3, 1, 2)  # (1, C_p, H, W)
        bev: Tensor = self.backbone(pseudo)
        if self.frequency_head is None:
            return (bev,)
        return bev, torch.sigmoid(self.frequency_head(bev))[0]


class MotionGraph(nn.Module):
    """``bev (1, C, H, W)``, ``xy (M, 2)`` → :data:`MOTION_OUTPUTS` (``(M, 6K)``, ``(M, K)``…)."""

    def __init__(self, model: EgoNeMo) -> None:
        super().__init__()
        self.motion_head = model.motion_head
        self.num_components = model.num_components

    def forward(self, bev: Tensor, xy: Tensor) -> tuple[Tensor, ...]:
        raw = self.motion_head(bev, xy[None])[0]  # (M, 6K)
        mix = SWGMM.from_raw(raw, self.num_components)
        return (
            raw,
            mix.log_weights,
            mix.mean_speed,
            mix.mean_heading,
            mix.std_speed,
            mix.std_heading,
            mix.rho,
        )


def check_exportable(model: EgoNeMo) -> None:
    """Raise :class:`EgonemoError` for the model kinds the ONNX export does not cover."""
    if model.pillars is None:
        raise EgonemoError("ONNX export covers point-cloud models only (model.input: points)")
    if model.cfg.motion_head.frame == "geometry":
        raise EgonemoError(
            "ONNX export does not cover model.motion_head.frame: geometry (its occupancy "
            "image and Gaussian filters are not exported)"
        )


def float32_copy(model: EgoNeMo) -> EgoNeMo:
    """``model`` in eval mode with ``precision: float32`` (what the ONNX graphs compute)."""
    model = model.eval()
    if model.cfg.precision != "float32":
        model.cfg = dataclasses.replace(model.cfg, precision="float32")
    return model


def example_scan(num_points: int, extent_m: float, seed: int = 0) -> Tensor:
    """``(N, 4)`` float32 random points over the crop (and some outside it), z in ±2 m."""
    g = torch.Generator().manual_seed(seed)
    pts = torch.rand(num_points, 4, generator=g) * 2 - 1
    return pts * torch.tensor([0.6 * extent_m, 0.6 * extent_m, 2.0, 1.0])


@torch.no_grad()
def export_onnx(model: EgoNeMo, out: str | os.PathLike[str]) -> ExportPaths:
    """Write the two graphs for ``out`` (see :func:`export_paths`); returns their paths."""
    check_exportable(model)
    model = float32_copy(model)
    paths = export_paths(out)
    paths.encoder.parent.mkdir(parents=True, exist_ok=True)
    encoder = ScanEncoder(model).eval()
    points = example_scan(2000, model.grid.extent_m)
    enc_outputs = ["bev"] if model.frequency_head is None else ["bev", "frequency"]
    _export(encoder, (points,), paths.encoder, ["points"], enc_outputs, {"points": {0: "N"}})
    bev = encoder(points)[0]
    xy = example_scan(100, model.grid.extent_m, seed=1)[:, :2].contiguous()
    dynamic = {"xy": {0: "M"}, **{name: {0: "M"} for name in MOTION_OUTPUTS}}
    _export(
        MotionGraph(model).eval(), (bev, xy), paths.motion, ["bev", "xy"], MOTION_OUTPUTS, dynamic
    )
    return paths


def _export(
    module: nn.Module,
    args: tuple[Tensor, ...],
    path: Path,
    inputs: list[str],
    outputs: list[str] | tuple[str, ...],
    dynamic_axes: dict[str, dict[int, str]],
) -> None:
    # The TorchScript exporter (dynamo=False, deprecated since torch 2.9 but still in 2.13):
    # the fixed-shape graphs trace as they are, in a second, with no onnxscript; the dynamo
    # exporter also takes them but needs onnxscript and is ~6x slower. Its tracer warnings are
    # about shape checks on sizes that are fixed (C, H, W); they and the deprecation notices
    # are silenced.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)  # type: ignore[attr-defined]
        warnings.filterwarnings(
            "ignore", "You are using the legacy TorchScript", DeprecationWarning
        )
        warnings.filterwarnings("ignore", "The feature will be removed", DeprecationWarning)
        torch.onnx.export(
            module,
            args,
            str(path),
            input_names=inputs,
            output_names=list(outputs),
            dynamic_axes=dynamic_axes,
            opset_version=OPSET,
            dynamo=False,
        )


class Verification(NamedTuple):
    """How far the ONNX graphs are from PyTorch (max abs differences over the checked scans)."""

    bev: float
    frequency: float
    """0 for a model without a frequency head."""
    motion: float
    """Over the raw values and the parameters (mean headings compared on the circle)."""

    @property
    def max(self) -> float:
        """The largest of the three."""
        return max(self.bev, self.frequency, self.motion)


def _session(path: Path) -> Any:
    import onnxruntime as ort  # type: ignore[import-untyped]

    options = ort.SessionOptions()
    options.log_severity_level = 3
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


@torch.no_grad()
def verify_export(
    model: EgoNeMo,
    paths: ExportPaths,
    num_scans: int = 3,
    num_points: tuple[int, ...] = (500, 3000, 17),
    num_queries: int = 100,
    seed: int = 0,
) -> Verification:
    """Run the graphs with onnxruntime and ``model`` with PyTorch on random scans and queries.

    The reference is the model's own path (``encode``, ``frequency``, ``motion``), not the
    export wrappers, so the fixed-shape pillar scatter is checked too.
    """
    model = float32_copy(model)
    encoder, motion = _session(paths.encoder), _session(paths.motion)
    bev_d, freq_d, motion_d = 0.0, 0.0, 0.0
    for i in range(num_scans):
        extent = model.grid.extent_m
        points = example_scan(num_points[i % len(num_points)], extent, seed + i)
        points[0, 0] = float("nan")  # a non-finite point must be dropped
        xy = example_scan(num_queries, extent, seed + 100 + i)[:, :2].contiguous()
        bev = model.encode([points])
        outs = encoder.run(None, {"points": points.numpy()})
        bev_d = max(bev_d, float(np.abs(outs[0] - bev.numpy()).max()))
        if model.frequency_head is not None:
            freq = model.frequency(bev)[0].numpy()
            freq_d = max(freq_d, float(np.abs(outs[1] - freq).max()))
        mix = model.motion(bev, xy[None])
        raw = model.motion_head(bev, xy[None])[0]
        # the same features into both, so this checks the motion graph alone (the encoder
        # graph is checked above; its 1e-6 differences grow through a trained MLP)
        got = motion.run(None, {"bev": bev.numpy(), "xy": xy.numpy()})
        want = [
            raw,
            mix.log_weights[0],
            mix.mean_speed[0],
            mix.mean_heading[0],
            mix.std_speed[0],
            mix.std_heading[0],
            mix.rho[0],
        ]
        for name, g, w in zip(MOTION_OUTPUTS, got, want, strict=True):
            diff = np.abs(g - w.numpy())
            if name == "mean_heading":  # 0 and 2π are the same heading
                diff = np.minimum(diff, 2 * np.pi - diff)
            motion_d = max(motion_d, float(diff.max()))
    return Verification(bev_d, freq_d, motion_d)


class Latency(NamedTuple):
    """Median seconds for one scan + its queries (encode, frequency map, mixtures)."""

    torch_s: float
    """PyTorch, the eager modules."""
    torch_optimized_s: float
    """PyTorch, the inference form (:func:`~egonemo.model.inference.optimize_for_inference`)."""
    onnxruntime_s: float
    """onnxruntime, the two graphs."""


@torch.no_grad()
def measure_latency(
    model: EgoNeMo,
    paths: ExportPaths,
    num_points: int = 30000,
    num_queries: int = 100,
    repeats: int = 20,
) -> Latency:
    """Median wall time of PyTorch and onnxruntime on one random scan and ``num_queries``."""
    from egonemo.model.inference import optimize_for_inference

    model = float32_copy(model)
    fast = optimize_for_inference(model)
    encoder, motion = _session(paths.encoder), _session(paths.motion)
    points = example_scan(num_points, model.grid.extent_m)
    xy = example_scan(num_queries, model.grid.extent_m, seed=1)[:, :2].contiguous()

    def run_torch(net: EgoNeMo) -> None:
        bev = net.encode([points])
        if net.frequency_head is not None:
            net.frequency(bev)
        net.motion(bev, xy[None])

    def run_ort() -> None:
        outs = encoder.run(None, {"points": points.numpy()})
        motion.run(None, {"bev": outs[0], "xy": xy.numpy()})

    def median(fn: Any) -> float:
        fn()  # warm-up
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        return statistics.median(times)

    return Latency(
        median(lambda: run_torch(model)), median(lambda: run_torch(fast)), median(run_ort)
    )
