"""Stop a diverging run: NaN/inf in an input batch, the loss, the gradient norm or the weights.

Every check runs before the values it guards can reach the weights or a checkpoint: the batch before the
forward pass, the loss before backward, the gradient norm before the optimizer step, the weights after it
(before any epoch-end checkpoint). The first failure raises :class:`TrainingDiverged`, naming the stage,
the epoch and the step; every command turns it into one ``error:`` line and exit code
:data:`drpose.errors.DIVERGED_EXIT` (:mod:`drpose.cli.user_errors`). ``SaveOnInterrupt`` does not write
non-finite weights, so ``last.ckpt`` keeps the last finite state.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import lightning as L
import torch

from drpose.errors import TrainingDiverged


def _tensors(value: Any, name: str = "batch") -> Iterator[tuple[str, torch.Tensor]]:
    """(name, tensor) of every tensor in a nested batch (dicts, lists, tuples)."""
    if isinstance(value, torch.Tensor):
        yield name, value
    elif isinstance(value, Mapping):
        for k, v in value.items():
            yield from _tensors(v, f"{name}[{k!r}]")
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            yield from _tensors(v, f"{name}[{i}]")


def weights_finite(module: torch.nn.Module) -> bool:
    """Every floating-point parameter and buffer of ``module`` is finite."""
    return all(torch.isfinite(t).all() for t in module.state_dict().values() if t.is_floating_point())


class DivergenceGuard(L.Callback):
    """Raise :class:`TrainingDiverged` at the first non-finite batch, loss, gradient norm or weight."""

    def __init__(self, stage: str) -> None:
        self.stage = stage

    @staticmethod
    def _any_rank(trainer: L.Trainer, bad: bool) -> bool:
        """``bad`` on any process (under DDP every rank then stops at the same step instead of hanging)."""
        return trainer.strategy.reduce_boolean_decision(bad, all=False)

    def _stop(self, trainer: L.Trainer, what: str) -> None:
        raise TrainingDiverged(f"{self.stage} stage diverged at epoch {trainer.current_epoch}, step "
                               f"{trainer.global_step}: {what}")

    def on_train_batch_start(self, trainer: L.Trainer, pl_module: L.LightningModule, batch: Any,
                             batch_idx: int) -> None:
        bad = [(name, t) for name, t in _tensors(batch) if t.is_floating_point() and not torch.isfinite(t).all()]
        if self._any_rank(trainer, bool(bad)):
            what = (f"{bad[0][0]} of batch {batch_idx} holds {int((~torch.isfinite(bad[0][1])).sum())} NaN/inf values"
                    if bad else f"batch {batch_idx} of another process holds NaN/inf values")
            self._stop(trainer, f"{what} (input data that escaped validation)")

    def on_before_backward(self, trainer: L.Trainer, pl_module: L.LightningModule, loss: torch.Tensor) -> None:
        if self._any_rank(trainer, not bool(torch.isfinite(loss).all())):
            self._stop(trainer, f"the training loss is {loss.detach().float().mean().item()} (lower the learning "
                                f"rate, or check the data)")

    def on_before_optimizer_step(self, trainer: L.Trainer, pl_module: L.LightningModule, optimizer: Any) -> None:
        if getattr(trainer.precision_plugin, "scaler", None) is not None:
            return  # float16 loss scaling: an inf gradient makes the scaler skip the step and lower its scale
        grads = [p.grad.detach() for p in pl_module.parameters() if p.grad is not None]
        if grads:  # gradients are already averaged over processes: every rank sees the same norm
            norm = torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g.float()) for g in grads]))
            if not torch.isfinite(norm):
                self._stop(trainer, f"the gradient norm is {norm.item()} (lower the learning rate, or clip "
                                    f"gradients: trainer.gradient_clip_val)")

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any,
                           batch_idx: int) -> None:
        if not weights_finite(pl_module):
            self._stop(trainer, "the weights hold NaN/inf after the optimizer step (lower the learning rate)")
