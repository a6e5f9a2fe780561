"""Pieces both training stages share: the published LR schedule, losses, the frozen predictor."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from drpose.geometry.skeleton import flip_pose
from drpose.metrics.losses import mpjpe_loss, weighted_mpjpe

LOSSES: dict[str, Callable[[torch.Tensor, torch.Tensor], torch.Tensor]] = {
    "weighted_mpjpe": weighted_mpjpe,
    "mpjpe": mpjpe_loss,
}


def lr_factor(epoch: int, decay: float, decay_every_5: float) -> float:
    """LR multiplier at the start of 0-based ``epoch``: after each finished epoch e (1-based),
    lr *= decay_every_5 if e % 5 == 0 else decay (docs/method.md#training)."""
    factor = 1.0
    for e in range(1, epoch + 1):
        factor *= decay_every_5 if e % 5 == 0 else decay
    return factor


def build_optimizer(params, optim_cfg) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LambdaLR]:
    """Adam (amsgrad) with the per-epoch schedule."""
    opt = torch.optim.Adam(params, lr=optim_cfg["lr"], amsgrad=optim_cfg.get("amsgrad", True))
    decay, every5 = optim_cfg.get("decay", 0.95), optim_cfg.get("decay_every_5", 0.5)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda e: lr_factor(e, decay, every5))
    return opt, sched


def predict_with_flip(predictor: nn.Module, x: torch.Tensor, flip: bool = True) -> torch.Tensor:
    """Predictor output with test-time flip: mean of f(x) and flip(f(flip(x))) (docs/method.md#training)."""
    if not flip:
        return predictor(x)
    both = predictor(torch.cat([x, flip_pose(x)]))  # (2B, 17, 3)
    a, b = both.chunk(2)
    return 0.5 * (a + flip_pose(b))


@torch.inference_mode()
def predict_dataset(predictor: nn.Module, pose_2d: torch.Tensor, flip: bool = True, chunk: int = 8192) -> torch.Tensor:
    """Frozen predictor over a whole split (chunked), for the per-dataset cache of initial poses."""
    was_training = predictor.training
    predictor.eval()
    device = next(predictor.parameters()).device
    out = [predict_with_flip(predictor, pose_2d[i : i + chunk].to(device), flip).cpu() for i in range(0, len(pose_2d), chunk)]
    predictor.train(was_training)
    return torch.cat(out) if out else pose_2d.new_zeros((0, pose_2d.shape[1], 3))
