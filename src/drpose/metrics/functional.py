"""Pure pose-error functions over batched poses ``(..., J, C)`` (docs/method.md#reductions-and-metrics).

Every function keeps the inputs' units: feed millimetres to get millimetres (PCK thresholds are in the
same units, so PCK / AUC expect millimetres). Errors are root-relative only if the inputs are.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

# MPI-INF-3DHP PCK/AUC joints in Human3.6M order: all but 0 Hip, 7 Spine, 9 Neck/Nose
# (docs/method.md#mpi-inf-3dhp-data).
PCK_EXCLUDED_JOINTS = (0, 7, 9)
PCK_JOINTS = tuple(j for j in range(17) if j not in PCK_EXCLUDED_JOINTS)
# AUC thresholds 0, 5, ..., 150 mm.
AUC_THRESHOLDS_MM = tuple(float(t) for t in range(0, 155, 5))


def check_pair(fn: str, pred: torch.Tensor, target: torch.Tensor) -> None:
    if pred.shape != target.shape:
        raise ValueError(
            f"{fn}: pred and target must have the same shape (..., J, C), "
            f"got pred {tuple(pred.shape)} and target {tuple(target.shape)}"
        )
    if pred.ndim < 2:
        raise ValueError(f"{fn}: expected poses shaped (..., J, C), got a tensor of shape {tuple(pred.shape)}")
    if not (pred.is_floating_point() and target.is_floating_point()):
        raise TypeError(f"{fn}: expected floating-point poses, got pred {pred.dtype} and target {target.dtype}")


def per_joint_error(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Euclidean distance per joint: (..., J, C) -> (..., J)."""
    check_pair("per_joint_error", pred, target)
    return torch.linalg.vector_norm(pred - target, dim=-1)


def mpjpe(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Protocol #1, MPJPE: mean over joints of the Euclidean joint error, per pose: (..., J, C) -> (...)."""
    check_pair("mpjpe", pred, target)
    return torch.linalg.vector_norm(pred - target, dim=-1).mean(dim=-1)


def procrustes_align(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Similarity transform of each ``pred`` pose (scale, proper rotation, translation) closest to ``target``.

    Least squares ``min_{s,R,t} sum_j ||s pred_j R + t - target_j||^2`` with ``det R = +1`` (Umeyama,
    row-vector form), batched, computed in float64 and returned in float64: (..., J, C) -> (..., J, C).
    """
    check_pair("procrustes_align", pred, target)
    y = pred.to(torch.float64)
    x = target.to(torch.float64)
    mu_y = y.mean(dim=-2, keepdim=True)  # (..., 1, C)
    mu_x = x.mean(dim=-2, keepdim=True)
    y0 = y - mu_y  # (..., J, C)
    x0 = x - mu_x
    cross = y0.transpose(-1, -2) @ x0  # (..., C, C) = Y0^T X0
    u, sing, vh = torch.linalg.svd(cross)  # cross = U diag(S) V^T
    # Reflection fix: flip the last singular direction when U V^T would be a reflection (det = -1).
    det = torch.linalg.det(u @ vh)  # (...)
    sign = torch.where(det < 0, -1.0, 1.0).to(torch.float64)
    fix = torch.ones_like(sing)  # (..., C)
    fix[..., -1] = sign
    rot = (u * fix.unsqueeze(-2)) @ vh  # (..., C, C) = U diag(1, .., 1, sign) V^T
    # Optimal scale tr(D S) / ||Y0||^2; a pose collapsed to one point gets scale 0 (its best fit).
    norm_y = (y0 * y0).sum(dim=(-2, -1))  # (...)
    trace = (sing * fix).sum(dim=-1)  # (...)
    scale = torch.where(norm_y > 0, trace / norm_y.clamp_min(torch.finfo(torch.float64).tiny), 0.0)
    return scale[..., None, None] * (y0 @ rot) + mu_x  # (..., J, C)


def p_mpjpe(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Protocol #2, P-MPJPE: MPJPE after per-pose Procrustes alignment (scale, rotation, translation): (...)."""
    check_pair("p_mpjpe", pred, target)
    aligned = procrustes_align(pred, target)  # (..., J, C) float64
    err = torch.linalg.vector_norm(aligned - target.to(torch.float64), dim=-1).mean(dim=-1)  # (...)
    return err.to(torch.promote_types(pred.dtype, target.dtype))


def _select_joints(fn: str, errors: torch.Tensor, joints: Sequence[int] | None) -> torch.Tensor:
    """Errors (..., J) restricted to ``joints`` (default: the 3DHP 14-joint subset of H36M-17)."""
    num = errors.shape[-1]
    chosen = PCK_JOINTS if joints is None else tuple(int(j) for j in joints)
    if joints is None and num != 17:
        raise ValueError(f"{fn}: the default 3DHP joint subset needs 17 joints (Human3.6M order), got {num}; "
                         "pass joints=... explicitly")
    if not chosen:
        raise ValueError(f"{fn}: joints is empty")
    bad = [j for j in chosen if not 0 <= j < num]
    if bad:
        raise ValueError(f"{fn}: joint indices {bad} out of range for poses with {num} joints")
    return errors[..., list(chosen)]


def pck_from_errors(errors: torch.Tensor, threshold: float = 150.0) -> torch.Tensor:
    """3DHP PCK from joint errors (..., J): share of joints with error < threshold, per pose: (...)."""
    return (errors < threshold).to(errors.dtype).mean(dim=-1)


def auc_from_errors(errors: torch.Tensor, thresholds: Sequence[float] | torch.Tensor | None = None) -> torch.Tensor:
    """3DHP AUC from joint errors (..., J): PCK averaged over thresholds (default 0, 5, ..., 150), per pose."""
    grid = torch.as_tensor(AUC_THRESHOLDS_MM if thresholds is None else thresholds,
                           dtype=errors.dtype, device=errors.device)
    if grid.ndim != 1 or grid.numel() == 0:
        raise ValueError(f"auc: thresholds must be a non-empty 1-D sequence, got shape {tuple(grid.shape)}")
    hits = errors.unsqueeze(-1) < grid  # (..., J, T)
    return hits.to(errors.dtype).mean(dim=(-2, -1))  # (...)


def pck(pred: torch.Tensor, target: torch.Tensor, threshold: float = 150.0,
        joints: Sequence[int] | None = None) -> torch.Tensor:
    """3DHP PCK (mm): share of ``joints`` (default: 14, no Hip/Spine/Neck) with error < threshold: (...)."""
    check_pair("pck", pred, target)
    return pck_from_errors(_select_joints("pck", per_joint_error(pred, target), joints), threshold)


def auc(pred: torch.Tensor, target: torch.Tensor, thresholds: Sequence[float] | torch.Tensor | None = None,
        joints: Sequence[int] | None = None) -> torch.Tensor:
    """3DHP AUC (mm): mean PCK over thresholds 0, 5, ..., 150 on ``joints`` (default: the 14): (...)."""
    check_pair("auc", pred, target)
    return auc_from_errors(_select_joints("auc", per_joint_error(pred, target), joints), thresholds)
