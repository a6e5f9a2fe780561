"""Test-split evaluation: the initial predictor and every hypothesis reduction in one pass.

Result names (``results.json``): ``initial`` (the frozen predictor, flip TTA), ``p_agg`` (mean of the H
hypotheses), ``j_agg`` (JPMA joint-wise reprojection with the ground-truth root trajectory, the
evaluation protocol), ``oracle_p_best`` and ``oracle_j_best`` (best pose / best joint of H against the
ground truth: ORACLE numbers, not achievable without the ground truth). Plain names average as the
dataset's literature does (:data:`PLAIN_AVERAGES`); ``_framewise`` names are the mean over all poses.
Only the last sampling step is reported; ``per_step`` curves are labelled as such.
Smoothness per reduction: ``<name>/mpjve`` (mean per-joint velocity error, mm/frame) and ``<name>/accel_error``
(mm/frame^2), root-relative, differenced within each (clip, camera) only, action-wise and ``_framewise``; NaN
with ``smoothness_note`` saying why when the split does not hold every frame of its clips
(:class:`~drpose.metrics.temporal.TemporalErrorMetric`).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn
from torchmetrics import Metric

from drpose.diffusion.reduction import aggregate_jpma, average, oracle_best_joint, oracle_best_pose
from drpose.metrics.functional import mpjpe
from drpose.metrics.pose_error import PCKMetric, PoseErrorMetric
from drpose.metrics.temporal import TemporalErrorMetric
from drpose.metrics.uncertainty import UncertaintyMetric

INITIAL = "initial"
# What the plain metric names average, as each dataset's literature does: "groups" = the unweighted mean of
# the per-category means (Human3.6M, CMU: action-wise); "frames" = the mean over all poses (MPI-INF-3DHP),
# with the per-sequence mean as ``*_seqwise``. ``*_framewise`` is the mean over all poses either way.
PLAIN_AVERAGES = ("groups", "frames")
REPORTED = "j_agg"  # the headline reduction, whose uncertainty is reported

# Result name -> reduction of hypotheses (B, H, 17, 3) to poses (B, 17, 3), given the batch.
REDUCERS = {
    "p_agg": lambda hyps, b: average(hyps),
    "j_agg": lambda hyps, b: aggregate_jpma(hyps, b["pose_2d"], b["root"], b["camera"]),
    "oracle_p_best": lambda hyps, b: oracle_best_pose(hyps, b["pose_3d"]),  # ORACLE: uses ground truth
    "oracle_j_best": lambda hyps, b: oracle_best_joint(hyps, b["pose_3d"]),  # ORACLE: uses ground truth
}


class StepCurve(Metric):
    """Per-sampling-step frame-wise and group-wise MPJPE sums (mm) for one reduction."""

    full_state_update = False

    def __init__(self, num_steps: int, num_groups: int) -> None:
        super().__init__()
        self.add_state("group_sum", torch.zeros(num_steps, num_groups, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("group_count", torch.zeros(num_groups, dtype=torch.float64), dist_reduce_fx="sum")

    def update(self, per_step_error: torch.Tensor, group: torch.Tensor) -> None:
        # per_step_error (B, K) in mm
        k, g = self.group_sum.shape
        self.group_sum += torch.zeros(g, k, dtype=torch.float64, device=group.device).index_add_(
            0, group, per_step_error.double()
        ).T
        self.group_count += torch.bincount(group, minlength=g).double()

    def compute(self) -> dict[str, list[float]]:
        have = self.group_count > 0
        framewise = self.group_sum.sum(1) / self.group_count.sum()
        groupwise = (self.group_sum[:, have] / self.group_count[have]).mean(1)
        return {"mpjpe": groupwise.tolist(), "mpjpe_framewise": framewise.tolist()}


class PoseEvaluator(nn.Module):
    """Accumulates every metric of the evaluation protocol over a test split."""

    def __init__(
        self,
        action_names: list[str],
        scene_names: list[str] | None = None,
        modes: tuple[str, ...] = tuple(REDUCERS),
        num_steps: int = 0,
        plain_average: str = "groups",
    ) -> None:
        super().__init__()
        if plain_average not in PLAIN_AVERAGES:
            raise ValueError(f"plain_average={plain_average!r}: expected one of {list(PLAIN_AVERAGES)}")
        self.plain_average = plain_average
        self.action_names = list(action_names)
        self.scene_names = list(scene_names or [])
        self.modes = modes
        names = (INITIAL, *modes)
        g = len(self.action_names)
        self.errors = nn.ModuleDict({m: PoseErrorMetric(num_groups=g, group_names=self.action_names) for m in names})
        # Smoothness (MPJVE, acceleration error) within each (clip, camera): NaN with a reason without every frame.
        self.temporal = nn.ModuleDict({m: TemporalErrorMetric(num_groups=g, group_names=self.action_names)
                                       for m in names})
        self.pck = nn.ModuleDict()
        if self.scene_names:
            s = len(self.scene_names)
            self.pck = nn.ModuleDict({m: PCKMetric(num_groups=s, group_names=self.scene_names) for m in names})
        # Spread of the hypotheses around the reported pose (H >= 2): drpose.evaluation.uncertainty reads it.
        self.uncertainty = UncertaintyMetric() if REPORTED in modes else None
        self.curves = nn.ModuleDict()
        if num_steps > 0:
            self.curves = nn.ModuleDict({m: StepCurve(num_steps, g) for m in ("p_agg", "j_agg") if m in modes})

    @staticmethod
    def reduce(hyps: torch.Tensor, batch: dict[str, torch.Tensor], names: tuple[str, ...]) -> dict[str, torch.Tensor]:
        """The named reductions of the hypotheses (B, H, 17, 3) to one pose per sample."""
        return {n: REDUCERS[n](hyps, batch) for n in names}

    @torch.no_grad()
    def update(
        self, batch: dict[str, torch.Tensor], initial: torch.Tensor, hyps: torch.Tensor | None,
        steps: torch.Tensor | None = None, flip_gap: torch.Tensor | None = None,
    ) -> None:
        """One batch: the initial pose, hypotheses (B, H, 17, 3) or None, steps (B, K, H, 17, 3) or None and the
        predictor's flip-pass gap (B, 17, 3), which the uncertainty needs when H >= 2."""
        target, action = batch["pose_3d"], batch["action"]
        preds = {INITIAL: initial}
        if hyps is not None:
            preds.update(self.reduce(hyps, batch, self.modes))
            if self.uncertainty is not None and hyps.shape[1] >= 2:
                if flip_gap is None:
                    raise ValueError("PoseEvaluator.update: the uncertainty of H >= 2 hypotheses needs flip_gap")
                self.uncertainty.update(hyps, preds[REPORTED], target, batch["index"], flip_gap)
        order = [batch[k] for k in ("clip", "view", "frame")] if "frame" in batch else None
        for name, pred in preds.items():
            self.errors[name].update(pred, target, action)
            if order is not None:
                self.temporal[name].update(pred, target, action, *order)
            if self.scene_names:
                self.pck[name].update(pred, target, batch["scene"])
        if steps is not None and self.curves:
            b, k = steps.shape[:2]
            flat = steps.flatten(0, 1)  # (B*K, H, 17, 3)
            rep = {key: v.repeat_interleave(k, 0) for key, v in batch.items() if torch.is_tensor(v)}
            reduced = self.reduce(flat, rep, tuple(self.curves))
            for name, pose in reduced.items():
                err = mpjpe(pose, rep["pose_3d"]).view(b, k) * 1000.0
                self.curves[name].update(err, action)

    def _plain(self, key: str, by_group: Any, by_frame: Any) -> dict[str, Any]:
        """The plain ``key`` (see PLAIN_AVERAGES), ``key_framewise``, and ``key_seqwise`` for frame-wise plain keys."""
        if self.plain_average == "frames":
            return {key: by_frame, f"{key}_framewise": by_frame, f"{key}_seqwise": by_group}
        return {key: by_group, f"{key}_framewise": by_frame}

    def compute(self) -> tuple[dict[str, Any], list[dict[str, Any]]]:
        """Flat results and the per-action table (one row per action category)."""
        flat: dict[str, Any] = {}
        table: dict[str, dict[str, Any]] = {a: {"action": a} for a in self.action_names}
        for name, metric in self.errors.items():
            res = metric.compute()
            for key in ("mpjpe", "p_mpjpe"):
                flat.update(self._plain(f"{name}/{key}", float(res[key]), float(res[f"{key}_framewise"])))
            for action, row in res["per_group"].items():
                table[action]["n"] = int(row["n"])
                table[action][f"{name}/mpjpe"] = float(row["mpjpe"])
                table[action][f"{name}/p_mpjpe"] = float(row["p_mpjpe"])
        for name, metric in self.temporal.items():
            if not metric.update_called:
                continue
            res = metric.compute()
            for key in ("mpjve", "accel_error"):
                flat.update(self._plain(f"{name}/{key}", float(res[key]), float(res[f"{key}_framewise"])))
            if res["reason"]:
                flat["smoothness_note"] = f"mpjve and accel_error are NaN: {res['reason']}"
            for action, row in res["per_group"].items():
                table[action][f"{name}/mpjve"] = row["mpjve"]
                table[action][f"{name}/accel_error"] = row["accel_error"]
        for name, metric in self.pck.items():
            res = metric.compute()
            flat[f"{name}/pck"], flat[f"{name}/auc"] = float(res["pck"]), float(res["auc"])
            for scene, row in res["per_group"].items():
                flat[f"{name}/pck_{scene}"] = float(row["pck"])
                flat[f"{name}/auc_{scene}"] = float(row["auc"])
        if self.pck:
            main = "j_agg" if "j_agg" in self.pck else INITIAL
            flat["pck"], flat["auc"] = flat[f"{main}/pck"], flat[f"{main}/auc"]
            for scene in self.scene_names:
                flat[f"pck_{scene}"] = flat[f"{main}/pck_{scene}"]
        for name, curve in self.curves.items():
            res = curve.compute()
            flat.update(self._plain(f"per_step/{name}/mpjpe", res["mpjpe"], res["mpjpe_framewise"]))
        rows = [r for r in table.values() if r.get("n", 0) > 0]
        return flat, rows
