"""Callbacks the interruption tests inject with ``+callbacks.<name>._target_=interrupt_callbacks.<Class>``."""

from __future__ import annotations

import os
import signal

import lightning as L


class SignalAt(L.Callback):
    """Send ``signum`` to this process at (epoch, batch) of the given stage (``predictor``/``drpose``)."""

    def __init__(self, kind: str, epoch: int, batch: int, signum: str = "SIGKILL") -> None:
        self.kind, self.epoch, self.batch = kind, epoch, batch
        self.signum = getattr(signal, signum)

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if (pl_module.hparams.get("kind") == self.kind and trainer.current_epoch == self.epoch
                and batch_idx == self.batch):
            os.kill(os.getpid(), self.signum)
