"""Callbacks the divergence tests inject with ``+callbacks.<name>._target_=divergence_callbacks.<Class>``."""

from __future__ import annotations

import lightning as L
import torch


def _at(pl_module: L.LightningModule, trainer: L.Trainer, kind: str, epoch: int) -> bool:
    return pl_module.hparams.get("kind") == kind and trainer.current_epoch == epoch


class HugeLearningRateAt(L.Callback):
    """From ``epoch`` of the stage ``kind`` (``predictor``/``drpose``) on, every optimizer's lr is 1e30."""

    def __init__(self, kind: str, epoch: int) -> None:
        self.kind, self.epoch = kind, epoch

    def on_train_epoch_start(self, trainer, pl_module) -> None:
        if _at(pl_module, trainer, self.kind, self.epoch):
            for opt in trainer.optimizers:
                for group in opt.param_groups:
                    group["lr"] = 1e30


class PoisonBatchAt(L.Callback):
    """Set one value of the batch's ``pose_2d`` to NaN at (epoch, batch) of the stage ``kind``."""

    def __init__(self, kind: str, epoch: int, batch: int) -> None:
        self.kind, self.epoch, self.batch = kind, epoch, batch

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if _at(pl_module, trainer, self.kind, self.epoch) and batch_idx == self.batch:
            batch["pose_2d"].view(-1)[0] = torch.nan
