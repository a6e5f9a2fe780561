"""Stage 1: train the deterministic initial predictor (docs/method.md#initial-predictors, #training)."""

from __future__ import annotations

from typing import Any

import lightning as L
import torch
from torchmetrics import MeanMetric

from drpose.lit.common import LOSSES, build_optimizer, predict_with_flip
from drpose.metrics.functional import mpjpe
from drpose.models.registry import build_predictor

def predictor_from_cfg(pcfg: dict[str, Any]) -> torch.nn.Module:
    """Build the predictor named in a ``predictor`` config group (every key but ``name`` is an argument)."""
    kwargs = {k: v for k, v in pcfg.items() if k != "name"}
    return build_predictor(pcfg["name"], **kwargs)


class PredictorModule(L.LightningModule):
    """The predictor alone, trained with (weighted) MPJPE and flip augmentation; selected on val MPJPE."""

    def __init__(self, cfg: dict[str, Any]) -> None:
        super().__init__()
        self.save_hyperparameters({"cfg": cfg, "kind": "predictor"})
        self.cfg = cfg
        self.predictor = predictor_from_cfg(cfg["predictor"])
        self.loss_fn = LOSSES[cfg["stages"]["predictor"]["loss"]]
        self.val_mpjpe = MeanMetric()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return predict_with_flip(self.predictor, x, flip=True)

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        pred = self.predictor(batch["pose_2d"])  # (B, 17, 3)
        loss = self.loss_fn(pred, batch["pose_3d"])
        self.log("train/loss", loss, prog_bar=True, on_step=True, on_epoch=True, batch_size=len(pred))
        return loss

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        pred = self(batch["pose_2d"])
        self.val_mpjpe.update(mpjpe(pred, batch["pose_3d"]) * 1000.0)  # frame-wise, mm

    def on_validation_epoch_end(self) -> None:
        self.log("val/mpjpe", self.val_mpjpe.compute(), prog_bar=True, sync_dist=False)
        self.val_mpjpe.reset()

    def configure_optimizers(self) -> dict[str, Any]:
        opt, sched = build_optimizer(self.predictor.parameters(), self.cfg["optim"])
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "epoch"}}
