"""Training losses on 3D poses: plain and joint-weighted MPJPE, scalar, differentiable.

Which loss trains which network: docs/method.md#training.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from drpose.metrics.functional import check_pair

# Per-joint weights of the weighted MPJPE, Human3.6M-17 order (DC-GCT and the refiner).
JOINT_WEIGHTS = (1.0, 1.0, 2.5, 2.5, 1.0, 2.5, 2.5, 1.0, 1.0, 1.0, 1.5, 1.5, 4.0, 4.0, 1.5, 4.0, 4.0)


def mpjpe_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """MPJPE loss: mean over samples and joints of ||pred_j - target_j||_2 (HTNet's loss): scalar."""
    check_pair("mpjpe_loss", pred, target)
    return torch.linalg.vector_norm(pred - target, dim=-1).mean()


def weighted_mpjpe(pred: torch.Tensor, target: torch.Tensor,
                   weights: Sequence[float] | torch.Tensor = JOINT_WEIGHTS) -> torch.Tensor:
    """Weighted MPJPE: mean over samples and joints of w_j * ||pred_j - target_j||_2, a scalar
    (docs/method.md#reductions-and-metrics)."""
    check_pair("weighted_mpjpe", pred, target)
    w = torch.as_tensor(weights, dtype=pred.dtype, device=pred.device)
    if w.shape != (pred.shape[-2],):
        raise ValueError(f"weighted_mpjpe: weights must have one value per joint, shape ({pred.shape[-2]},), "
                         f"got shape {tuple(w.shape)}")
    dist = torch.linalg.vector_norm(pred - target, dim=-1)  # (..., J)
    return (dist * w).mean()
