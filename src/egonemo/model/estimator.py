"""The inference API: a trained EgoNeMo turns one LiDAR scan into a :class:`MoDField`.

    est = MoDEstimator.from_checkpoint("runs/ours/last.ckpt", device="cpu")
    field = est.estimate(points)                  # (N, 3|4) in the scan's base frame
    field.log_prob(xy, speed, heading)            # (M,) numpy

A checkpoint is a ``torch.save`` dict (loaded with ``weights_only=True``, so it holds only
tensors and plain data)::

    format: "egonemo-checkpoint", format_version: 1, egonemo_version: str,
    state_dict: the EgoNeMo weights, config: config_to_dict(EgoNeMoConfig),
    config_hash: str, seed: int, step: int, data_manifest_hash: str | None,
    training_places: list[str] | None (``WORLD/PLACE`` keys, :mod:`egonemo.provenance`)
"""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numba
import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from egonemo.config import (
    ConfigError,
    atomic_write_bytes,
    config_from_dict,
    config_hash,
    config_to_dict,
)
from egonemo.data.scan_checks import check_points
from egonemo.errors import CheckpointError, EgonemoError
from egonemo.field import mixture_log_prob
from egonemo.mixture import SWGMM, check_query_shapes
from egonemo.model.bev import BEVGrid, Padding, bilinear_sample
from egonemo.model.canonical import canonical_turn
from egonemo.model.ensemble import RotationEnsembleField, rotate_cloud, rotation_angles
from egonemo.model.inference import optimize_for_inference
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import EgoNeMoConfig
from egonemo.provenance import checkpoint_training_places

CHECKPOINT_FORMAT = "egonemo-checkpoint"
CHECKPOINT_VERSION = 1
_REQUIRED_KEYS = ("format", "format_version", "state_dict", "config", "seed", "step")


def save_checkpoint(
    path: str | os.PathLike[str],
    model: EgoNeMo,
    config: EgoNeMoConfig,
    *,
    seed: int,
    step: int,
    data_manifest_hash: str | None = None,
    training_places: Sequence[str] | None = None,
) -> None:
    """Write a self-describing checkpoint atomically (a reader never sees half a file).

    ``training_places``: the ``WORLD/PLACE`` keys of the places the weights were trained on
    (:mod:`egonemo.provenance`), or None where they are not known.
    """
    from egonemo import __version__

    payload = {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_VERSION,
        "egonemo_version": __version__,
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "config": config_to_dict(config),
        "config_hash": config_hash(config),
        "seed": int(seed),
        "step": int(step),
        "data_manifest_hash": data_manifest_hash,
        "training_places": None if training_places is None else sorted(training_places),
    }
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    atomic_write_bytes(Path(path), buffer.getvalue())


def load_checkpoint(path: str | os.PathLike[str]) -> tuple[dict[str, Any], EgoNeMoConfig]:
    """The checkpoint dict and its resolved config, validated; raises :class:`CheckpointError`."""
    source = Path(path)
    if not source.is_file():
        raise CheckpointError(f"checkpoint {source} does not exist (or is not a file)")
    try:
        payload = torch.load(source, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many kinds for a truncated or foreign file
        raise CheckpointError(
            f"checkpoint {source} cannot be read ({type(err).__name__}: {err}); is it a "
            "complete file written by egonemo?"
        ) from err
    if (
        isinstance(payload, dict)
        and "egonemo" in payload
        and "pytorch-lightning_version" in payload
    ):
        payload = _from_lightning(payload)
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{source} is not an egonemo checkpoint (no format marker)")
    missing = [k for k in _REQUIRED_KEYS if k not in payload]
    if missing:
        raise CheckpointError(f"checkpoint {source} lacks the keys {', '.join(missing)}")
    if payload["format_version"] != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"checkpoint {source} has format version {payload['format_version']}; this egonemo "
            f"reads version {CHECKPOINT_VERSION}"
        )
    try:
        config = config_from_dict(EgoNeMoConfig, payload["config"], source=f"{source} config")
    except ConfigError as err:
        raise CheckpointError(str(err)) from err
    return payload, config


def _from_lightning(ckpt: dict[str, Any]) -> dict[str, Any]:
    """A training checkpoint (``egonemo train``'s ``best.ckpt``/``last.ckpt``) as a payload."""
    meta = ckpt["egonemo"]
    prefix = "model."
    return {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_VERSION,
        "state_dict": {
            k.removeprefix(prefix): v for k, v in ckpt["state_dict"].items() if k.startswith(prefix)
        },
        "config": meta["config"],
        "seed": meta["seed"],
        "step": ckpt.get("global_step", 0),
        "data_manifest_hash": meta.get("data_manifest_hash"),
        "training_places": meta.get("training_places"),
    }


def resolve_device(device: str | torch.device) -> torch.device:
    """``"auto"`` → CUDA if available, else CPU; anything else as torch reads it."""
    if str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


def _as_points(points: npt.ArrayLike | Tensor, device: torch.device) -> Tensor:
    if not isinstance(points, Tensor):
        # A copy: records are read-only memory maps, which torch cannot wrap.
        points = np.array(points, dtype=np.float32)
    cloud = torch.as_tensor(points)
    if cloud.ndim != 2 or cloud.shape[1] not in (3, 4):
        raise ValueError(f"points must be (N, 3) or (N, 4) in the base frame, got {cloud.shape}")
    return cloud.to(device=device, dtype=torch.float32)


def _as_xy(xy: npt.ArrayLike | Tensor, device: torch.device) -> Tensor:
    t = torch.as_tensor(np.array(xy, dtype=np.float32) if not isinstance(xy, Tensor) else xy)
    if t.ndim != 2 or t.shape[1] != 2:
        raise ValueError(f"xy must be (M, 2) base-frame positions, got {tuple(t.shape)}")
    return t.to(device=device, dtype=torch.float32)


@numba.njit(cache=True)
def _head_to_parameters(
    out: np.ndarray, k: int, vector: bool, frame_rad: np.ndarray
) -> np.ndarray:  # pragma: no cover
    """:func:`~egonemo.model.heads.mixture_raw` and :meth:`SWGMM.from_raw`'s transforms (default
    clamps) for the motion MLP's output ``out (M, K·P)``, compiled.

    ``vector``: each component's heading is a 2-vector (P = 7), else an angle (P = 6);
    ``frame_rad (M,)`` the local frame's angle added to the headings, or empty. Returns float64
    ``(6, M, K)``: log-weights, mean speeds, mean headings in [0, 2π), speed and heading
    standard deviations and correlations.
    """
    m = out.shape[0]
    per = 7 if vector else 6
    params = np.empty((6, m, k))
    for i in range(m):
        top = -np.inf
        for j in range(k):
            top = max(top, out[i, per * j])
        total = 0.0
        for j in range(k):
            total += np.exp(out[i, per * j] - top)
        log_total = np.log(total)
        for j in range(k):
            b = per * j
            angle = np.arctan2(out[i, b + 3], out[i, b + 2]) if vector else out[i, b + 2]
            if frame_rad.size:
                angle += frame_rad[i]
            after = b + 4 if vector else b + 3  # the log-variances and the correlation
            params[0, i, j] = out[i, b] - top - log_total
            params[1, i, j] = max(out[i, b + 1], 0.0) + np.log1p(np.exp(-abs(out[i, b + 1])))
            params[2, i, j] = angle % (2.0 * np.pi)
            params[3, i, j] = np.exp(0.5 * min(max(out[i, after], -10.0), 10.0))
            params[4, i, j] = np.exp(0.5 * min(max(out[i, after + 1], -10.0), 10.0))
            params[5, i, j] = 0.99 * np.tanh(out[i, after + 2])
    return params


@numba.njit(cache=True)
def _bilinear_rows(
    table: np.ndarray, xy: np.ndarray, n: int, half_m: float, cell_m: float, zeros: bool
) -> np.ndarray:  # pragma: no cover
    """:func:`~egonemo.model.bev.bilinear_sample` of a ``(n·n, C)`` table at ``xy (M, 2)``
    (``zeros``: its zero padding, else the clamped border)."""
    m, c = xy.shape[0], table.shape[1]
    out = np.zeros((m, c), np.float32)
    for i in range(m):
        px = (xy[i, 0] + half_m) / cell_m - 0.5
        py = (xy[i, 1] + half_m) / cell_m - 0.5
        if not zeros:  # the hot path of the predictor: four corners always inside
            px, py = min(max(px, 0.0), n - 1.0), min(max(py, 0.0), n - 1.0)
            x0, y0 = min(int(np.floor(px)), n - 2), min(int(np.floor(py)), n - 2)
            fx, fy = np.float32(px - x0), np.float32(py - y0)
            r = y0 * n + x0
            for j in range(c):
                top = table[r, j] * (1 - fx) + table[r + 1, j] * fx
                bottom = table[r + n, j] * (1 - fx) + table[r + n + 1, j] * fx
                out[i, j] = top * (1 - fy) + bottom * fy
            continue
        px, py = min(max(px, -2.0), n + 1.0), min(max(py, -2.0), n + 1.0)
        x0, y0 = int(np.floor(px)), int(np.floor(py))
        fx, fy = np.float32(px - x0), np.float32(py - y0)
        for dy in range(2):
            for dx in range(2):
                ix, iy = x0 + dx, y0 + dy
                if ix < 0 or ix >= n or iy < 0 or iy >= n:
                    continue  # a corner beyond the grid adds nothing
                wgt = (fx if dx else 1 - fx) * (fy if dy else 1 - fy)
                r = iy * n + ix
                for j in range(c):
                    out[i, j] += wgt * table[r, j]
    return out


class _FastMotionHead:
    """The motion head of one scan with few dispatches: a compiled bilinear read
    (:func:`_bilinear_rows`), torch matmuls, compiled raw-to-parameter transforms
    (:func:`_head_to_parameters`).

    The same arithmetic as :class:`~egonemo.model.heads.MotionHead` followed by
    :meth:`SWGMM.from_raw` (tested equal), on a ``(H·W, C)`` feature table copied once.
    """

    def __init__(self, model: EgoNeMo, bev: Tensor, padding: Padding = "border") -> None:
        _, c, h, w = bev.shape
        self.zeros = padding == "zeros"
        self.table = bev[0].permute(1, 2, 0).reshape(h * w, c).contiguous().numpy()  # (H·W, C)
        self.n = model.grid.num_cells
        self.half, self.cell = model.grid.half_extent_m, model.grid.cell_m
        linears = [m for m in model.motion_head.mlp if isinstance(m, torch.nn.Linear)]
        # Transposed views, not copies: the matmul reads either layout.
        self.layers = [(m.weight.detach().T, m.bias.detach()) for m in linears]
        self.k = model.num_components
        self.head = model.motion_head

    def parameters(self, xy: np.ndarray) -> np.ndarray:
        """The mixture parameters at ``xy (M, 2)`` as one float64 ``(6, M, K)`` array."""
        feats = _bilinear_rows(
            self.table, xy.astype(np.float32), self.n, self.half, self.cell, self.zeros
        )
        h, frame_rad = self.head.split(torch.from_numpy(feats))  # (M, C'), (M,) or None
        for i, (weight_t, bias) in enumerate(self.layers):
            h = torch.addmm(bias, h, weight_t)
            if i < len(self.layers) - 1:
                h.relu_()
        frame = np.empty(0) if frame_rad is None else frame_rad.double().numpy()
        return _head_to_parameters(h.numpy(), self.k, self.head.heading == "vector", frame)

    def arrays(self, xy: np.ndarray) -> tuple[np.ndarray, ...]:
        """The mixture parameters at ``xy (M, 2)`` as float64 ``(M, K)`` arrays."""
        return tuple(self.parameters(xy))

    def query(self, xy: np.ndarray) -> SWGMM:
        params = torch.from_numpy(self.parameters(xy)).float()  # as the model's own forward
        return SWGMM.from_parameters(*params)


class LidarMoDField:
    """The MoD predicted from one scan: SWGMMs and frequency at any base-frame (x, y).

    Positions outside the 20 m crop read the border features (the encoder saw nothing there),
    or with ``padding="zeros"`` zero features as the paper's model does beyond its crop;
    :meth:`contains` tells which positions are inside.
    """

    def __init__(self, model: EgoNeMo, bev: Tensor, padding: Padding = "border") -> None:
        """``bev``: ``(1, C, H, W)`` features of the scan, from ``model.encode``."""
        if padding not in ("border", "zeros"):
            raise ValueError(f"padding must be border or zeros, not {padding!r}")
        self.model = model
        self.bev = bev
        self.padding: Padding = padding
        self.grid: BEVGrid = model.grid
        self._frequency: Tensor | None = None
        self._fast_head: _FastMotionHead | None = None

    @torch.no_grad()
    def query(self, xy: npt.ArrayLike | Tensor) -> SWGMM:
        """Mixtures with batch shape ``(M,)`` at positions ``xy (M, 2)``.

        On the CPU the motion head runs with few dispatches (:class:`_FastMotionHead`): the
        trajectory predictor queries ~150 positions per step, where torch's per-op dispatch
        would cost several times the arithmetic. Elsewhere (CUDA) it is the model's forward.
        """
        if self.bev.device.type == "cpu":
            if self._fast_head is None:
                self._fast_head = _FastMotionHead(self.model, self.bev, self.padding)
            pos = np.asarray(xy.cpu() if isinstance(xy, Tensor) else xy, dtype=np.float32)
            if pos.ndim != 2 or pos.shape[1] != 2:
                raise ValueError(f"xy must be (M, 2), got {pos.shape}")
            return self._fast_head.query(pos)
        pos_t = _as_xy(xy, self.bev.device)
        return self.model.motion(self.bev, pos_t[None], padding=self.padding).reshape(len(pos_t))

    def log_prob(
        self,
        xy: npt.ArrayLike,
        speed: npt.ArrayLike,
        heading: npt.ArrayLike,
        heading_std_rad: float | None = None,
    ) -> np.ndarray:
        """Log density ``(M,)`` (float64) of velocities (m/s, rad) ``(M,)`` observed at
        ``xy (M, 2)``; other shapes raise ValueError."""
        check_query_shapes(xy, speed, heading)
        return mixture_log_prob(self.query(xy), speed, heading, heading_std_rad)

    def frequency_map(self) -> Tensor:
        """``(H, W)`` frequency scores on the BEV grid, indexed ``[iy, ix]``."""
        if self._frequency is None:
            if self.model.frequency_head is None:
                raise EgonemoError(
                    "this model has no frequency head (trained with the 'motion' preset), so "
                    "it predicts no frequency"
                )
            with torch.no_grad():
                self._frequency = self.model.frequency(self.bev)[0]
        return self._frequency

    def frequency(self, xy: npt.ArrayLike) -> np.ndarray:
        """Frequency score ``(M,)`` in [0, 1] at ``xy (M, 2)`` (bilinear in the score map)."""
        pos = _as_xy(xy, self.bev.device)
        fmap = self.frequency_map()[None, None]  # (1, 1, H, W)
        return bilinear_sample(fmap, pos[None], self.grid)[0, :, 0].double().cpu().numpy()

    def contains(self, xy: npt.ArrayLike) -> np.ndarray:
        """``(M,)`` bool: inside the crop the model saw."""
        if isinstance(xy, np.ndarray) and xy.ndim == 2:
            h = self.grid.half_extent_m
            return np.asarray(((xy >= -h) & (xy < h)).all(axis=1))
        return self.grid.contains(_as_xy(xy, torch.device("cpu"))).numpy()

    def query_arrays(self, xy: np.ndarray) -> tuple[np.ndarray, ...] | None:
        """The mixtures at ``xy (M, 2)`` as float64 ``(M, K)`` arrays (log-weights, mean speeds,
        mean headings, speed and heading stds, correlations), or None off the CPU.

        An optional fast path of the :class:`~egonemo.field.MoDField` interface: the
        trajectory predictor uses it when a field has it, skipping the tensors in between.
        """
        if self.bev.device.type != "cpu":
            return None
        if self._fast_head is None:
            self._fast_head = _FastMotionHead(self.model, self.bev, self.padding)
        return self._fast_head.arrays(np.asarray(xy, dtype=np.float64))


ScanField = LidarMoDField | RotationEnsembleField
"""What :meth:`MoDEstimator.estimate` returns: one reading of the scan, or an ensemble of turns."""


class MoDEstimator:
    """A trained EgoNeMo in evaluation mode, ready to map scans to MoD fields."""

    def __init__(
        self,
        model: EgoNeMo,
        config: EgoNeMoConfig,
        device: torch.device,
        optimize: bool = True,
        rotations: int = 1,
    ) -> None:
        """``optimize``: estimate with the inference form of the model (BatchNorm folded, small
        convolutions as matmuls, the pillars as compiled loops:
        :func:`~egonemo.model.inference.optimize_for_inference`, the same outputs within 1e-5);
        False runs the modules as trained. ``rotations``: read each scan under that many turns
        and average the maps (:mod:`egonemo.model.ensemble`; 1, the paper's single reading,
        gives a :class:`LidarMoDField`, more a :class:`RotationEnsembleField` at that many
        times the encoder's cost). A model with ``model.canonical`` reads each scan turned
        into its canonical frame (:mod:`egonemo.model.canonical`), so its fields are always
        :class:`RotationEnsembleField` s, the R turns counted from that frame."""
        rotation_angles(rotations)  # raises ValueError for anything but an integer >= 1
        self.rotations = rotations
        """How many turns of each scan :meth:`estimate` reads (1: the paper's model)."""
        self.model = model.to(device).eval()
        """The network as trained (eval mode): its weights, config and state dict."""
        self.config = config
        self.device = device
        self.inference_model = optimize_for_inference(self.model) if optimize else self.model
        """What :meth:`estimate` runs: ``model`` itself, or its inference form."""
        self.training_places: list[str] | None = None
        """The ``WORLD/PLACE`` keys of the places the checkpoint was trained on
        (:mod:`egonemo.provenance`); None where it does not record them."""

    @classmethod
    def from_model(
        cls,
        model: EgoNeMo,
        config: EgoNeMoConfig,
        device: str | torch.device | None = None,
        optimize: bool = True,
        rotations: int = 1,
    ) -> MoDEstimator:
        """Wrap an in-memory model (by default on the device its weights are on)."""
        dev = next(model.parameters()).device if device is None else resolve_device(device)
        return cls(model, config, dev, optimize, rotations)

    @classmethod
    def from_checkpoint(
        cls,
        path: str | os.PathLike[str],
        device: str | torch.device = "cpu",
        optimize: bool = True,
        rotations: int = 1,
    ) -> MoDEstimator:
        """Load a checkpoint written by :func:`save_checkpoint`; ``device`` may be ``"auto"``;
        ``optimize`` and ``rotations`` as in the constructor."""
        payload, config = load_checkpoint(path)
        model = EgoNeMo(config.model)
        try:
            model.load_state_dict(payload["state_dict"], strict=True)
        except RuntimeError as err:
            raise CheckpointError(
                f"checkpoint {path}: the weights do not fit the model its config describes: {err}"
            ) from err
        estimator = cls(model, config, resolve_device(device), optimize, rotations)
        estimator.training_places = checkpoint_training_places(payload, str(path))
        return estimator

    @classmethod
    def pretrained(
        cls,
        name: str = "egonemo-synth",
        device: str | torch.device = "auto",
        optimize: bool = True,
        rotations: int = 1,
    ) -> MoDEstimator:
        """A model that ships with the package (:mod:`egonemo.pretrained`; its card is
        ``docs/pretrained.md``), its file checked against its recorded SHA-256."""
        from egonemo.pretrained import pretrained_checkpoint

        return cls.from_checkpoint(pretrained_checkpoint(name), device, optimize, rotations)

    @torch.no_grad()
    def estimate(self, points: npt.ArrayLike | Tensor, padding: Padding = "border") -> ScanField:
        """The MoD field of one scan ``(N, 3|4)`` (x, y, z[, intensity]) in its base frame;
        ``padding``: what it answers outside the crop (:class:`LidarMoDField`). Raises
        :class:`~egonemo.errors.DataError` for a scan that :func:`egonemo.read_scan` refuses
        (empty, transposed, in centimetres or millimetres, none of it in the crop; see
        :mod:`egonemo.data.scan_checks`), and warns when its floor is off the base frame's."""
        return self.estimate_batch([points], padding)[0]

    @torch.no_grad()
    def estimate_batch(
        self, scans: Sequence[npt.ArrayLike | Tensor], padding: Padding = "border"
    ) -> list[ScanField]:
        """One field per scan, encoded in a single forward pass (with its ``rotations`` turns
        of every scan).

        Each scan is checked first (:func:`~egonemo.data.scan_checks.check_points`: the errors
        and warnings of :func:`egonemo.read_scan`, and a warning when its floor is not where
        the base frame has it)."""
        names = ["points"] if len(scans) == 1 else [f"scans[{i}]" for i in range(len(scans))]
        for scan, name in zip(scans, names, strict=True):
            check_points(scan, name, stacklevel=4)  # past torch.no_grad's wrapper: the caller
        clouds = [_as_points(p, self.device) for p in scans]
        model = self.inference_model
        canonical = self.config.model.canonical != "none"
        if self.rotations == 1 and not canonical:
            bev = model.encode(clouds)  # (B, C, H, W)
            return [LidarMoDField(model, bev[i : i + 1], padding) for i in range(len(clouds))]
        # Each scan's turns: 2πk/R from its canonical frame (from its own frame if it has none).
        bases = [canonical_turn(c, model.grid) if canonical else 0.0 for c in clouds]
        angles = [[base + a for a in rotation_angles(self.rotations)] for base in bases]
        turned = [
            rotate_cloud(c, a) for c, turns in zip(clouds, angles, strict=True) for a in turns
        ]
        bev = model.encode(turned)  # (B·R, ...)
        members = [LidarMoDField(model, bev[i : i + 1], padding) for i in range(len(bev))]
        r = self.rotations
        return [
            RotationEnsembleField(turns, members[i * r : (i + 1) * r])
            for i, turns in enumerate(angles)
        ]
