"""Stage 1: train the deterministic initial predictor (docs/method.md#initial-predictors, #training)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import lightning as L
import torch
from torchmetrics import MeanMetric

from drpose.lit.common import (
    check_windows,
    lightning_optimizers,
    predict_with_flip,
    predictor_input,
)
from drpose.metrics.functional import mpjpe


class PredictorModule(L.LightningModule):
    """The predictor alone, trained with (weighted) MPJPE and flip augmentation; selected on val MPJPE.

    Parts as :class:`drpose.lit.drpose_module.DRPoseModule`'s (built by :func:`drpose.lit.build.predictor_module`):
    the ``predictor``, the ``loss`` ``(pred, target) -> scalar``, the ``optimizer`` factory and the resolved
    ``config``, stored as the hyper-parameters and never read here.
    """

    def __init__(self, predictor: torch.nn.Module, loss: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
                 optimizer: Callable[..., torch.optim.Optimizer], config: dict[str, Any] | None = None) -> None:
        super().__init__()
        self.save_hyperparameters({"cfg": config, "kind": "predictor"})
        self.predictor = predictor
        self.loss_fn = loss
        self.optimizer = optimizer
        self.val_mpjpe = MeanMetric()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return predict_with_flip(self.predictor, x, flip=True)

    def on_fit_start(self) -> None:
        dm = self.trainer.datamodule
        check_windows(self.predictor, getattr(dm, "window", 1), getattr(dm, "causal", False))

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        pred = self.predictor(predictor_input(self.predictor, batch))  # (B, 17, 3)
        loss = self.loss_fn(pred, batch["pose_3d"])
        self.log("train/loss", loss, prog_bar=True, on_step=True, on_epoch=True, batch_size=len(pred))
        return loss

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        pred = self(predictor_input(self.predictor, batch))  # (B, 17, 3), flip TTA
        self.val_mpjpe.update(mpjpe(pred, batch["pose_3d"]) * 1000.0)  # frame-wise, mm

    def on_validation_epoch_end(self) -> None:
        self.log("val/mpjpe", self.val_mpjpe.compute(), prog_bar=True, sync_dist=False)
        self.val_mpjpe.reset()

    def configure_optimizers(self) -> dict[str, Any]:
        return lightning_optimizers(self.optimizer, self.predictor.parameters())
