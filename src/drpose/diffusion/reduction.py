"""Reducing H hypotheses (B, H, J, 3) to one pose (B, J, 3) (docs/method.md#reductions-and-metrics).

Their names (results.json key, long name, Table 5 label) are in :mod:`drpose.reduction_names`.
``p_agg`` and ``j_agg`` are deployable; ``oracle_p_best`` and ``oracle_j_best`` read the ground truth and
must be labelled as oracles wherever their numbers are shown.
"""

from __future__ import annotations

import torch

from drpose.geometry.cameras import CAMERA_VECTOR_SIZE, project_to_2d


def _check_hyps(fn: str, hyps: torch.Tensor) -> None:
    if hyps.ndim != 4 or hyps.shape[-1] != 3:
        raise ValueError(f"{fn}: hyps must have shape (B, H, J, 3), got {tuple(hyps.shape)}")


def _check_target(fn: str, hyps: torch.Tensor, target: torch.Tensor) -> None:
    _check_hyps(fn, hyps)
    B, _, J, _ = hyps.shape
    if target.shape != (B, J, 3):
        raise ValueError(f"{fn}: target must have shape ({B}, {J}, 3) to match hyps, got {tuple(target.shape)}")


def _pick(hyps: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """hyps (B, H, J, 3) and per-joint hypothesis index (B, J) -> (B, J, 3)."""
    idx = index[:, None, :, None].expand(-1, 1, -1, 3)  # (B, 1, J, 3)
    return torch.gather(hyps, 1, idx).squeeze(1)


def average(hyps: torch.Tensor) -> torch.Tensor:
    """P-Agg: the mean of the H hypotheses (paper Table 5 "Average")."""
    _check_hyps("average", hyps)
    return hyps.mean(dim=1)


def aggregate_jpma(hyps: torch.Tensor, x_2d: torch.Tensor, root: torch.Tensor, camera: torch.Tensor) -> torch.Tensor:
    """J-Agg (JPMA, D3DP): per joint, the hypothesis whose reprojection is nearest the input 2D."""
    _check_hyps("aggregate_jpma", hyps)
    B, _, J, _ = hyps.shape
    expect = {"x_2d": (x_2d, (B, J, 2)), "root": (root, (B, 3)), "camera": (camera, (B, CAMERA_VECTOR_SIZE))}
    for name, (value, shape) in expect.items():
        if value.shape != shape:
            raise ValueError(f"aggregate_jpma: {name} must have shape {shape} to match hyps, got {tuple(value.shape)}")
    absolute = hyps + root[:, None, None, :]  # (B, H, J, 3) camera frame: add the root trajectory
    proj = project_to_2d(absolute, camera[:, None, :])  # (B, H, J, 2), full Human3.6M model
    err = torch.linalg.norm(proj - x_2d[:, None], dim=-1)  # (B, H, J)
    return _pick(hyps, err.argmin(dim=1))


def oracle_best_pose(hyps: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """P-Best (oracle, needs ground truth): per sample, the hypothesis with the lowest MPJPE."""
    _check_target("oracle_best_pose", hyps, target)
    mpjpe = torch.linalg.norm(hyps - target[:, None], dim=-1).mean(dim=-1)  # (B, H)
    best = mpjpe.argmin(dim=1)  # (B,)
    return hyps[torch.arange(hyps.shape[0], device=hyps.device), best]


def oracle_best_joint(hyps: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """J-Best (oracle, needs ground truth): per joint, the hypothesis with the lowest error."""
    _check_target("oracle_best_joint", hyps, target)
    err = torch.linalg.norm(hyps - target[:, None], dim=-1)  # (B, H, J)
    return _pick(hyps, err.argmin(dim=1))
