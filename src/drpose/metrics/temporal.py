"""Smoothness metrics over time: velocity error (MPJVE) and acceleration error, pure functions and a
DDP-correct torchmetrics class (docs/method.md#smoothness-metrics).

- MPJVE, as VideoPose3D's ``mean_velocity_error`` (Pavllo et al., CVPR 2019): first differences along
  time of prediction and ground truth, the Euclidean norm per joint of their difference, the mean.
- Acceleration error, as HMMR/VIBE's ``compute_error_accel`` (Kanazawa et al. CVPR 2019, Kocabas et al.
  CVPR 2020): second differences ``p[t-1] - 2 p[t] + p[t+1]``, the norm per joint, the mean.

Both are taken on root-relative poses without any alignment, and only between frames that follow each
other (frame f and f + 1 at the file's frame rate) in one (clip, camera) sequence. A velocity term belongs
to the group (action category) of its sequence; the action-wise mean is the unweighted mean of the groups'
means over terms, the frame-wise mean the plain mean of every term, as for MPJPE.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torchmetrics import Metric
from torchmetrics.utilities import dim_zero_cat

from drpose.metrics.functional import check_pair
from drpose.metrics.pose_error import _group_names

TIME_DIM = -3  # poses are (..., F, J, C): frames, joints, coordinates


def velocity_error(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """VideoPose3D's velocity error per frame pair, mean over joints: (..., F, J, C) -> (..., F-1)."""
    check_pair("velocity_error", pred, target)
    diff = torch.diff(pred, dim=TIME_DIM) - torch.diff(target, dim=TIME_DIM)  # (..., F-1, J, C)
    return torch.linalg.vector_norm(diff, dim=-1).mean(dim=-1)  # (..., F-1)


def second_difference(poses: torch.Tensor) -> torch.Tensor:
    """``p[t-1] - 2 p[t] + p[t+1]`` along time (HMMR/VIBE): (..., F, J, C) -> (..., F-2, J, C)."""
    return poses[..., :-2, :, :] - 2.0 * poses[..., 1:-1, :, :] + poses[..., 2:, :, :]


def acceleration_error(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """HMMR/VIBE's acceleration error per frame triple, mean over joints: (..., F, J, C) -> (..., F-2)."""
    check_pair("acceleration_error", pred, target)
    diff = second_difference(pred) - second_difference(target)  # (..., F-2, J, C)
    return torch.linalg.vector_norm(diff, dim=-1).mean(dim=-1)  # (..., F-2)


def mean_acceleration(poses: torch.Tensor) -> torch.Tensor:
    """The motion's own acceleration magnitude per frame triple, mean over joints: (..., F, J, C) -> (..., F-2)."""
    return torch.linalg.vector_norm(second_difference(poses), dim=-1).mean(dim=-1)  # (..., F-2)


def consecutive_starts(sequence: torch.Tensor, frame: torch.Tensor, span: int) -> torch.Tensor:
    """Rows i of time-sorted rows where rows i .. i + span hold frames f .. f + span of one sequence: (M,)."""
    n = len(frame)
    if n <= span:
        return torch.zeros(0, dtype=torch.int64, device=frame.device)
    ok = torch.ones(n - span, dtype=torch.bool, device=frame.device)  # (N - span,)
    for k in range(1, span + 1):
        ok &= (sequence[k : n - span + k] == sequence[: n - span]) & (frame[k : n - span + k] == frame[: n - span] + k)
    return torch.nonzero(ok).flatten()


class TemporalErrorMetric(Metric):
    """MPJVE (mm/frame) and acceleration error (mm/frame^2) per group and overall, DDP-correct.

    ``update`` takes poses in metres with each pose's group, clip, camera (view) and frame. The states are
    "cat" states, gathered from every process; ``compute()`` drops the rows whose (clip, view, frame) was
    already counted (DistributedSampler's padding repeats rows), sorts by (clip, view, frame) and
    differences within each (clip, view). Frames must be consecutive within every (clip, view): with a gap
    (``data.limit``, ``data.test_stride`` > 1, a subset of rows) every value is NaN and ``reason`` says why.

    ``compute()`` returns ``mpjve``, ``accel_error`` (action-wise), ``mpjve_framewise``,
    ``accel_error_framewise``, ``n`` (distinct poses), ``reason`` ("" when valid) and ``per_group``
    {name: {"mpjve", "accel_error", "n"}} for each group with at least one velocity term (``n``: its
    velocity terms).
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
        for name in ("pred", "target", "group", "clip", "view", "frame"):
            self.add_state(name, default=[], dist_reduce_fx="cat")

    def update(self, pred: torch.Tensor, target: torch.Tensor, group: torch.Tensor, clip: torch.Tensor,
               view: torch.Tensor, frame: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Add poses pred, target (B, J, 3) metres with group, clip, view, frame (B,) int; mask (B,) keeps rows."""
        cls = type(self).__name__
        if pred.ndim != 3 or pred.shape != target.shape:
            raise ValueError(f"{cls}.update: pred and target must both be (B, J, 3), "
                             f"got {tuple(pred.shape)} and {tuple(target.shape)}")
        b = pred.shape[0]
        for name, t in (("group", group), ("clip", clip), ("view", view), ("frame", frame)):
            if t.shape != (b,) or t.is_floating_point() or t.dtype == torch.bool:
                raise ValueError(f"{cls}.update: {name} must be an integer tensor of shape ({b},), "
                                 f"got {t.dtype} of shape {tuple(t.shape)}")
        if b and (int(group.min()) < 0 or int(group.max()) >= self.num_groups):
            raise ValueError(f"{cls}.update: group values must lie in [0, {self.num_groups})")
        keep = torch.ones(b, dtype=torch.bool, device=pred.device) if mask is None else mask
        if keep.shape != (b,) or keep.dtype != torch.bool:
            raise ValueError(f"{cls}.update: mask must be a bool tensor of shape ({b},), got {tuple(keep.shape)}")
        self.pred.append(pred[keep].to(torch.float64))  # (b, J, 3) metres
        self.target.append(target[keep].to(torch.float64))
        for name, t in (("group", group), ("clip", clip), ("view", view), ("frame", frame)):
            getattr(self, name).append(t[keep].to(torch.int64))

    def sorted_rows(self) -> dict[str, torch.Tensor]:
        """The states gathered, one row per (clip, view, frame), sorted by clip, view, frame."""
        rows = {k: dim_zero_cat(getattr(self, k)) for k in ("pred", "target", "group", "clip", "view", "frame")}
        order = torch.arange(len(rows["frame"]), device=rows["frame"].device)
        for key in ("frame", "view", "clip"):  # stable sorts, least significant key first
            order = order[rows[key][order].argsort(stable=True)]
        rows = {k: v[order] for k, v in rows.items()}
        key = torch.stack([rows["clip"], rows["view"], rows["frame"]], dim=1)  # (N, 3)
        first = torch.ones(len(key), dtype=torch.bool, device=key.device)
        first[1:] = (key[1:] != key[:-1]).any(dim=1)  # a repeated row follows its first copy
        return {k: v[first] for k, v in rows.items()}

    def compute(self) -> dict[str, Any]:
        """Action-wise and frame-wise MPJVE and acceleration error (mm), or NaN with a reason."""
        if isinstance(self.frame, list) and not self.frame:
            raise RuntimeError(f"{type(self).__name__}.compute: no poses were counted")
        rows = self.sorted_rows()
        n = len(rows["frame"])  # distinct poses
        sequence = rows["clip"] * (int(rows["view"].max()) + 1) + rows["view"]  # (N,) one id per (clip, view)
        same = sequence[1:] == sequence[:-1]
        gap = same & (rows["frame"][1:] != rows["frame"][:-1] + 1)  # (N-1,)
        reason = ""
        if bool((rows["clip"] < 0).any() or (rows["view"] < 0).any() or (rows["frame"] < 0).any()):
            reason = "the dataset gives no (clip, camera, frame) for its poses (-1): no order to difference in"
        elif bool(gap.any()):
            i = int(torch.nonzero(gap)[0])
            reason = (f"frames are not consecutive: clip {int(rows['clip'][i])} camera {int(rows['view'][i])} "
                      f"jumps from frame {int(rows['frame'][i])} to {int(rows['frame'][i + 1])} (data.limit, "
                      "data.test_stride > 1 or a subset of rows); smoothness needs every frame of a clip")
        elif not bool(same.any()):
            reason = "no (clip, camera) has two consecutive frames"
        if reason:
            nan = torch.tensor(float("nan"), dtype=torch.float64)
            return {"mpjve": nan, "accel_error": nan, "mpjve_framewise": nan, "accel_error_framewise": nan,
                    "n": torch.tensor(n), "reason": reason, "per_group": {}}
        pred, target = rows["pred"] * self.scale, rows["target"] * self.scale  # (N, J, 3) mm
        out: dict[str, Any] = {"n": torch.tensor(n), "reason": ""}
        sums, counts = {}, {}
        for name, span, error in (("mpjve", 1, velocity_error), ("accel_error", 2, acceleration_error)):
            start = consecutive_starts(sequence, rows["frame"], span)  # (M,)
            window = start[:, None] + torch.arange(span + 1, device=start.device)  # (M, span + 1)
            terms = error(pred[window], target[window]).flatten()  # (M,) one term per pair / triple
            group = rows["group"][start]  # (M,)
            zeros = torch.zeros(self.num_groups, dtype=torch.float64, device=terms.device)  # (G,)
            sums[name] = zeros.index_add(0, group, terms)
            counts[name] = torch.bincount(group, minlength=self.num_groups)  # (G,)
            has = counts[name] > 0
            nan = torch.tensor(float("nan"), dtype=torch.float64)
            out[name] = (sums[name][has] / counts[name][has]).mean() if bool(has.any()) else nan
            out[f"{name}_framewise"] = sums[name].sum() / counts[name].sum() if bool(has.any()) else nan
        has = counts["mpjve"] > 0
        out["per_group"] = {
            name: {"mpjve": float(sums["mpjve"][g] / counts["mpjve"][g]),
                   "accel_error": float(sums["accel_error"][g] / counts["accel_error"][g])
                   if counts["accel_error"][g] > 0 else float("nan"),
                   "n": int(counts["mpjve"][g])}
            for g, name in enumerate(self.group_names) if has[g]
        }
        return out
