"""Root trajectory from a root-relative 3D pose and its 2D keypoints (for deployable JPMA).

The official JPMA adds the ground-truth root before projecting (docs/method.md#reductions-and-metrics);
on a user's video there is none, so the root translation t is estimated per frame by linear least squares
on the pinhole model: ``f (X_j + t_x) = (u_j - c) (Z_j + t_z)`` (and the same in y), weighted by the
keypoint confidences.
"""

from __future__ import annotations

import torch


def estimate_root(pose_rel: torch.Tensor, x_2d: torch.Tensor, camera: torch.Tensor,
                  weights: torch.Tensor | None = None) -> torch.Tensor:
    """Camera-frame root position (N, 3) from pose_rel (N, J, 3), x_2d (N, J, 2) normalised, camera (N, 9).

    Distortion is ignored (the user's intrinsics have none); weights (N, J) default to 1.
    """
    n, j, _ = pose_rel.shape
    f, c = camera[:, None, 0:2], camera[:, None, 2:4]  # (N, 1, 2)
    d = x_2d - c  # (N, J, 2)
    w = torch.ones(n, j, dtype=pose_rel.dtype, device=pose_rel.device) if weights is None else weights
    w = w.clamp_min(0).sqrt()[..., None]  # (N, J, 1)
    zeros = torch.zeros_like(d[..., 0])
    # Rows for the x and y equations: [f_x, 0, -d_x] t = d_x Z - f_x X and [0, f_y, -d_y] t = d_y Z - f_y Y.
    ax = torch.stack([f[..., 0].expand(n, j), zeros, -d[..., 0]], dim=-1)  # (N, J, 3)
    ay = torch.stack([zeros, f[..., 1].expand(n, j), -d[..., 1]], dim=-1)
    bx = d[..., 0] * pose_rel[..., 2] - f[..., 0] * pose_rel[..., 0]  # (N, J)
    by = d[..., 1] * pose_rel[..., 2] - f[..., 1] * pose_rel[..., 1]
    a = torch.cat([ax, ay], dim=1) * torch.cat([w, w], dim=1)  # (N, 2J, 3)
    b = (torch.cat([bx, by], dim=1) * torch.cat([w, w], dim=1)[..., 0])[..., None]  # (N, 2J, 1)
    return torch.linalg.lstsq(a.double(), b.double()).solution[..., 0].to(pose_rel.dtype)  # (N, 3)
