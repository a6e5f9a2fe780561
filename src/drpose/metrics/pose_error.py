"""torchmetrics classes for evaluation: per-group MPJPE / P-MPJPE (Human3.6M, CMU) and PCK / AUC (3DHP).

Inputs are poses in metres, ``(B, J, 3)``, root-relative; ``scale`` (default 1000) turns them into the
millimetres every result is reported in (docs/method.md#evaluation-protocol).

DDP: every state is a per-group sum or count reduced with ``dist_reduce_fx="sum"``, so the result does
not depend on how samples are split across processes. One trap remains: ``DistributedSampler`` (which
Lightning puts in front of val/test loaders on several devices) pads the dataset by repeating its first
samples until every process has the same number, so those samples would be counted twice. Pass
``mask`` (B,) bool to ``update`` to drop them; :func:`distributed_padding_mask` computes it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torchmetrics import Metric

from drpose.metrics.functional import auc, mpjpe, p_mpjpe, pck


def distributed_padding_mask(num_samples: int, world_size: int, rank: int, start: int, length: int,
                             device: torch.device | str | None = None) -> torch.Tensor:
    """(length,) bool, False where ``DistributedSampler`` (``drop_last=False``) padded with a repeat.

    The sampler pads its index list to a multiple of ``world_size`` and gives process ``rank`` the
    positions ``rank, rank + world_size, ...``; a position >= ``num_samples`` is padding, shuffled or not.
    ``start`` is the first local position of the batch (``batch_idx * batch_size``), ``length`` its size.
    """
    if num_samples <= 0 or world_size <= 0 or not 0 <= rank < world_size:
        raise ValueError(f"distributed_padding_mask: need num_samples > 0, world_size > 0 and 0 <= rank < "
                         f"world_size, got num_samples={num_samples}, world_size={world_size}, rank={rank}")
    local = torch.arange(start, start + length, device=device)  # (length,)
    return rank + local * world_size < num_samples


def _group_names(cls: str, num_groups: int, group_names: Sequence[str] | None) -> list[str]:
    if num_groups <= 0:
        raise ValueError(f"{cls}: num_groups must be positive, got {num_groups}")
    if group_names is None:
        return [str(g) for g in range(num_groups)]
    names = [str(n) for n in group_names]
    if len(names) != num_groups:
        raise ValueError(f"{cls}: group_names has {len(names)} names for num_groups={num_groups}: {names}")
    if len(set(names)) != len(names):
        raise ValueError(f"{cls}: group_names must be unique, got {names}")
    return names


def _checked_rows(cls: str, num_groups: int, pred: torch.Tensor, target: torch.Tensor, group: torch.Tensor,
                  mask: torch.Tensor | None) -> torch.Tensor:
    """Validate an ``update`` call; returns the (B,) bool rows to count."""
    if pred.ndim != 3 or pred.shape != target.shape:
        raise ValueError(f"{cls}.update: pred and target must both be (B, J, 3), "
                         f"got pred {tuple(pred.shape)} and target {tuple(target.shape)}")
    batch = pred.shape[0]
    if group.shape != (batch,) or group.is_floating_point() or group.dtype == torch.bool:
        raise ValueError(f"{cls}.update: group must be an integer tensor of shape ({batch},), "
                         f"got {group.dtype} of shape {tuple(group.shape)}")
    if batch and (int(group.min()) < 0 or int(group.max()) >= num_groups):
        raise ValueError(f"{cls}.update: group values must lie in [0, {num_groups}), found "
                         f"{sorted(set(group[(group < 0) | (group >= num_groups)].tolist()))} "
                         "(-1 means the dataset has no such grouping, e.g. 'scene' outside 3DHP)")
    if mask is None:
        return torch.ones(batch, dtype=torch.bool, device=pred.device)
    if mask.shape != (batch,) or mask.dtype != torch.bool:
        raise ValueError(f"{cls}.update: mask must be a bool tensor of shape ({batch},), "
                         f"got {mask.dtype} of shape {tuple(mask.shape)}")
    return mask


def _per_group_sum(values: torch.Tensor, group: torch.Tensor, num_groups: int) -> torch.Tensor:
    """(B,) values summed into (G,) float64 bins by group."""
    out = torch.zeros(num_groups, dtype=torch.float64, device=values.device)
    return out.index_add(0, group, values.to(torch.float64))


class PoseErrorMetric(Metric):
    """MPJPE and P-MPJPE in mm per group (Human3.6M / CMU action categories) and overall.

    ``compute()`` returns:

    - ``mpjpe``, ``p_mpjpe``: group-wise ("action-wise") mean, the unweighted mean of the per-group means
      over the groups that received samples: the Human3.6M "Average";
    - ``mpjpe_framewise``, ``p_mpjpe_framewise``: plain mean over all poses (frame-wise);
    - ``n``: number of poses counted;
    - ``per_group``: {name: {"mpjpe", "p_mpjpe", "n"}} (Python numbers) for each group with samples.
    """

    is_differentiable = False
    higher_is_better = False
    full_state_update = False

    def __init__(self, num_groups: int, group_names: Sequence[str] | None = None, scale: float = 1000.0,
                 **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.num_groups = num_groups
        self.group_names = _group_names(type(self).__name__, num_groups, group_names)
        self.scale = float(scale)
        zeros = torch.zeros(num_groups, dtype=torch.float64)
        self.add_state("mpjpe_sum", zeros.clone(), dist_reduce_fx="sum")
        self.add_state("p_mpjpe_sum", zeros.clone(), dist_reduce_fx="sum")
        self.add_state("count", torch.zeros(num_groups, dtype=torch.int64), dist_reduce_fx="sum")

    def update(self, pred: torch.Tensor, target: torch.Tensor, group: torch.Tensor,
               mask: torch.Tensor | None = None) -> None:
        """Add poses pred, target (B, J, 3) in metres with their group (B,) int64; mask (B,) bool keeps rows."""
        keep = _checked_rows(type(self).__name__, self.num_groups, pred, target, group, mask)
        pred = pred[keep].to(torch.float64) * self.scale  # (b, J, 3) mm
        target = target[keep].to(torch.float64) * self.scale
        group = group[keep].to(torch.int64)
        self.mpjpe_sum = self.mpjpe_sum + _per_group_sum(mpjpe(pred, target), group, self.num_groups)
        self.p_mpjpe_sum = self.p_mpjpe_sum + _per_group_sum(p_mpjpe(pred, target), group, self.num_groups)
        self.count = self.count + torch.bincount(group, minlength=self.num_groups)

    def compute(self) -> dict[str, Any]:
        """Group-wise and frame-wise means (mm) and the per-group table; see the class docstring."""
        total = int(self.count.sum())
        if total == 0:
            raise RuntimeError(f"{type(self).__name__}.compute: no poses were counted (update was never "
                               "called, or every row was masked out)")
        has = self.count > 0  # (G,)
        n = self.count.to(torch.float64)
        group_mpjpe = self.mpjpe_sum[has] / n[has]  # (G',)
        group_p_mpjpe = self.p_mpjpe_sum[has] / n[has]
        names = [name for name, h in zip(self.group_names, has.tolist()) if h]
        return {
            "mpjpe": group_mpjpe.mean(),
            "p_mpjpe": group_p_mpjpe.mean(),
            "mpjpe_framewise": self.mpjpe_sum.sum() / total,
            "p_mpjpe_framewise": self.p_mpjpe_sum.sum() / total,
            "n": torch.tensor(total),
            "per_group": {
                name: {"mpjpe": float(a), "p_mpjpe": float(b), "n": int(c)}
                for name, a, b, c in zip(names, group_mpjpe, group_p_mpjpe, self.count[has])
            },
        }


class PCKMetric(Metric):
    """MPI-INF-3DHP PCK and AUC (percent, 14 joints) and MPJPE (mm, all joints), overall and per scene.

    Everything is frame-weighted (docs/method.md#mpi-inf-3dhp-data): ``pck``, ``auc``, ``mpjpe`` over all
    frames counted ("All"), and ``per_group`` {name: {"pck", "auc", "mpjpe", "n"}} for each group with
    samples; with the 3DHP scenes GS (TS1+TS2), noGS (TS3+TS4), Outdoor (TS5+TS6) as groups these are the
    paper's columns.
    PCK counts errors strictly below ``threshold`` mm; AUC averages PCK over 0, 5, ..., 150 mm.
    """

    is_differentiable = False
    higher_is_better = True
    full_state_update = False

    def __init__(self, num_groups: int, group_names: Sequence[str] | None = None, threshold: float = 150.0,
                 scale: float = 1000.0, joints: Sequence[int] | None = None, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.num_groups = num_groups
        self.group_names = _group_names(type(self).__name__, num_groups, group_names)
        self.threshold = float(threshold)
        self.scale = float(scale)
        self.joints = None if joints is None else [int(j) for j in joints]
        zeros = torch.zeros(num_groups, dtype=torch.float64)
        self.add_state("pck_sum", zeros.clone(), dist_reduce_fx="sum")
        self.add_state("auc_sum", zeros.clone(), dist_reduce_fx="sum")
        self.add_state("mpjpe_sum", zeros.clone(), dist_reduce_fx="sum")
        self.add_state("count", torch.zeros(num_groups, dtype=torch.int64), dist_reduce_fx="sum")

    def update(self, pred: torch.Tensor, target: torch.Tensor, group: torch.Tensor,
               mask: torch.Tensor | None = None) -> None:
        """Add poses pred, target (B, J, 3) in metres with their scene (B,) int64; mask (B,) bool keeps rows."""
        keep = _checked_rows(type(self).__name__, self.num_groups, pred, target, group, mask)
        pred = pred[keep].to(torch.float64) * self.scale  # (b, J, 3) mm
        target = target[keep].to(torch.float64) * self.scale
        group = group[keep].to(torch.int64)
        g = self.num_groups
        # Per-frame PCK / AUC over a fixed joint set: their frame mean is the joint-level share.
        self.pck_sum = self.pck_sum + _per_group_sum(pck(pred, target, self.threshold, self.joints), group, g)
        self.auc_sum = self.auc_sum + _per_group_sum(auc(pred, target, joints=self.joints), group, g)
        self.mpjpe_sum = self.mpjpe_sum + _per_group_sum(mpjpe(pred, target), group, g)
        self.count = self.count + torch.bincount(group, minlength=g)

    def compute(self) -> dict[str, Any]:
        """Frame-weighted PCK, AUC (percent) and MPJPE (mm), overall and per group; see the class docstring."""
        total = int(self.count.sum())
        if total == 0:
            raise RuntimeError(f"{type(self).__name__}.compute: no poses were counted (update was never "
                               "called, or every row was masked out)")
        n = self.count.to(torch.float64)
        has = self.count > 0  # (G,)
        group_pck = 100.0 * self.pck_sum[has] / n[has]  # (G',) percent
        group_auc = 100.0 * self.auc_sum[has] / n[has]
        group_mpjpe = self.mpjpe_sum[has] / n[has]  # (G',) mm
        names = [name for name, h in zip(self.group_names, has.tolist()) if h]
        return {
            "pck": 100.0 * self.pck_sum.sum() / total,
            "auc": 100.0 * self.auc_sum.sum() / total,
            "mpjpe": self.mpjpe_sum.sum() / total,
            "n": torch.tensor(total),
            "per_group": {
                name: {"pck": float(p), "auc": float(a), "mpjpe": float(m), "n": int(c)}
                for name, p, a, m, c in zip(names, group_pck, group_auc, group_mpjpe, self.count[has])
            },
        }
