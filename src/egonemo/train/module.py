"""The Lightning wrapper of :class:`egonemo.model.network.EgoNeMo`: one step, one optimiser.

All of the method lives in the plain ``nn.Module`` (its losses, grid sampling and presets);
this module only adds what Lightning needs: the training and validation steps, the logged
numbers, AdamW, moving a :class:`~egonemo.model.batch.Batch` to the device, and the egonemo
metadata (resolved config, seed, data manifest hash) inside every Lightning checkpoint.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from functools import partial
from typing import Any

import lightning.pytorch as pl
import torch

from egonemo.config import config_from_dict, config_to_dict
from egonemo.model.batch import Batch
from egonemo.model.losses import cell_averaged_motion_nll, motion_nll
from egonemo.model.network import EgoNeMo
from egonemo.model.presets import EgoNeMoConfig, LossConfig
from egonemo.yardsticks import MOVING_MIN_SPEED_MPS

#: The logged validation number ``best.ckpt`` is chosen by.
VAL_MOVING_NLL = "val/nll_moving"


def aux_weight_at(step: int, weight: float, fade_steps: int) -> float:
    """The auxiliary heading weight at optimiser step ``step``: ``weight`` falling linearly
    to 0 at ``fade_steps`` (``fade_steps`` 0: ``weight`` throughout)."""
    if fade_steps <= 0:
        return weight
    return weight * max(0.0, 1.0 - step / fade_steps)


def lr_factor(
    step: int, *, total_steps: int, warmup_steps: int, cosine: bool, final_fraction: float
) -> float:
    """The learning rate at optimiser step ``step`` as a fraction of the configured one.

    Linear warm-up over the first ``warmup_steps`` (from 1/warmup_steps at step 0), then either
    constant or a cosine from 1 to ``final_fraction`` at ``total_steps - 1``.
    """
    if step < warmup_steps:
        return (step + 1) / warmup_steps
    if not cosine:
        return 1.0
    span = max(total_steps - 1 - warmup_steps, 1)
    progress = min((step - warmup_steps) / span, 1.0)
    return final_fraction + (1 - final_fraction) * 0.5 * (1 + math.cos(math.pi * progress))


class EgoNeMoModule(pl.LightningModule):
    """Trains an :class:`EgoNeMo` with the losses of its preset."""

    def __init__(
        self,
        config: EgoNeMoConfig,
        seed: int = 0,
        data_manifest_hash: str | None = None,
        training_places: Sequence[str] | None = None,
    ) -> None:
        super().__init__()
        self.config = config
        self.seed = seed
        self.data_manifest_hash = data_manifest_hash
        # The places of the training split (egonemo.provenance), so that scoring at them warns.
        self.training_places = None if training_places is None else sorted(training_places)
        self.model = EgoNeMo(config.model)
        self._moving_sum, self._moving_scans = 0.0, 0
        # Lightning writes these into hparams.yaml and every checkpoint.
        self.save_hyperparameters(
            {
                "config": config_to_dict(config),
                "seed": seed,
                "data_manifest_hash": data_manifest_hash,
            }
        )

    def transfer_batch_to_device(
        self, batch: Batch, device: torch.device, dataloader_idx: int
    ) -> Batch:
        return batch.to(device)

    def on_train_epoch_start(self) -> None:
        # New random rotations and grid samples each epoch (see ScanRecordDataset.set_epoch).
        dataset = self.trainer.train_dataloader.dataset if self.trainer.train_dataloader else None
        while isinstance(dataset, torch.utils.data.Subset):
            dataset = dataset.dataset
        set_epoch = getattr(dataset, "set_epoch", None)
        if set_epoch is not None:
            set_epoch(self.current_epoch)

    def training_step(self, batch: Batch, batch_idx: int) -> torch.Tensor:
        # Grid sampling already happened in the dataset (DatasetConfig.grid_sampling).
        losses = self.model.compute_losses(self.model(batch), batch, self.step_losses())
        size = len(batch.motion_mask)
        self.log("train/loss", losses.total, prog_bar=True, batch_size=size)
        self.log("train/motion_nll", losses.motion, batch_size=size)
        if self.config.loss.frequency != "none":
            self.log("train/frequency_loss", losses.frequency, batch_size=size)
        if self.config.loss.heading_aux_weight > 0 and losses.heading_aux is not None:
            self.log("train/heading_aux", losses.heading_aux, batch_size=size)
        return losses.total

    def step_losses(self) -> LossConfig:
        """The loss config of this step: the auxiliary weight fades if it only warms up."""
        cfg = self.config.loss
        weight = aux_weight_at(self.global_step, cfg.heading_aux_weight, cfg.heading_aux_steps)
        return (
            cfg
            if weight == cfg.heading_aux_weight
            else dataclasses.replace(cfg, heading_aux_weight=weight)
        )

    def on_validation_epoch_start(self) -> None:
        self._moving_sum, self._moving_scans = 0.0, 0

    def validation_step(self, batch: Batch, batch_idx: int) -> None:
        # Every sample counts (no grid sampling) so the number is comparable across presets.
        outputs = self.model(batch)
        nll = motion_nll(
            outputs.mixture, batch.motion_speed_mps, batch.motion_heading_rad, batch.motion_mask
        )
        samples = int(batch.motion_mask.sum())
        self.log("val/nll", nll, prog_bar=True, batch_size=max(samples, 1), sync_dist=True)
        # What best.ckpt is chosen by: the paper's cell NLL over moving samples only, so that
        # standing people (easy to fit, many) do not decide which model is best.
        moving = batch.motion_mask & (batch.motion_speed_mps >= MOVING_MIN_SPEED_MPS)
        per_scan, has = cell_averaged_motion_nll(
            outputs.mixture,
            batch.motion_xy,
            batch.motion_speed_mps,
            batch.motion_heading_rad,
            moving,
        )
        self._moving_sum += float(per_scan[has].sum())
        self._moving_scans += int(has.sum())

    def on_validation_epoch_end(self) -> None:
        # Without a moving sample in the held-out scans, the all-sample NLL stands in.
        if self._moving_scans:
            value = torch.tensor(self._moving_sum / self._moving_scans)
        else:
            value = self.trainer.callback_metrics.get("val/nll", torch.tensor(float("inf")))
        self.log(VAL_MOVING_NLL, value, prog_bar=True, sync_dist=True)

    def configure_optimizers(self) -> Any:
        optim = self.config.optim
        opt = torch.optim.AdamW(self.parameters(), lr=optim.lr, weight_decay=optim.weight_decay)
        if optim.schedule == "constant" and optim.warmup_steps == 0:
            return opt
        total = max(int(self.trainer.estimated_stepping_batches), 1)
        factor = partial(
            lr_factor,
            total_steps=total,
            warmup_steps=optim.warmup_steps,
            cosine=optim.schedule == "cosine",
            final_fraction=optim.lr_final_fraction,
        )
        scheduler = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint["egonemo"] = {
            "config": config_to_dict(self.config),
            "seed": self.seed,
            "data_manifest_hash": self.data_manifest_hash,
            "training_places": self.training_places,
        }

    @classmethod
    def config_from_checkpoint(cls, checkpoint: dict[str, Any]) -> EgoNeMoConfig:
        """The resolved config stored in a Lightning checkpoint of this module."""
        return config_from_dict(EgoNeMoConfig, checkpoint["egonemo"]["config"])
