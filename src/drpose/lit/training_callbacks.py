"""Lightning callbacks that make training reproducible and interruptions harmless."""

from __future__ import annotations

import logging
from pathlib import Path

import lightning as L
import torch

from drpose.lit.divergence import weights_finite
from drpose.seeds import epoch_seed

log = logging.getLogger("drpose")


class EpochSeed(L.Callback):
    """Reseed the global RNG at every epoch start from (seed, epoch): dropout, timesteps and noise of an
    epoch then depend only on the seed and the epoch, so a run resumed from ``last.ckpt`` continues
    exactly as the uninterrupted run would have."""

    def __init__(self, seed: int) -> None:
        self.seed = int(seed)

    # Seeded right before the epoch's first batch: the data-loader iterator, created between the epoch-start
    # hook and the first batch, draws from the global RNG at a moment that differs in a resumed run.
    def on_train_batch_start(self, trainer: L.Trainer, pl_module: L.LightningModule, batch, batch_idx: int) -> None:
        if batch_idx == 0:
            torch.manual_seed(epoch_seed(self.seed, trainer.current_epoch))


class SaveOnInterrupt(L.Callback):
    """On Ctrl-C (SIGINT), SIGTERM or any crash during fit, save ``last.ckpt`` so ``ckpt_path=last`` resumes."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def on_exception(self, trainer: L.Trainer, pl_module: L.LightningModule, exception: BaseException) -> None:
        if trainer.global_step == 0:
            return
        if not weights_finite(pl_module):  # a diverged step: the last checkpoint written is the last finite state
            log.error("training stopped (%s) with NaN/inf weights: %s is not overwritten", type(exception).__name__,
                      self.path)
            return
        trainer.save_checkpoint(self.path, weights_only=False)
        log.warning("training interrupted (%s): saved %s; resume with ckpt_path=last", type(exception).__name__, self.path)
