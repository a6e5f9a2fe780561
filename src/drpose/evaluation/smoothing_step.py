"""The smoothed baseline (``eval.smooth``): single-frame predictions smoothed after the fact, per (clip,
camera), with a smoother chosen on the validation split and stored beside the checkpoint; never chosen on
the test set (docs/temporal.md#the-smoothed-baseline).

- ``none`` (default): nothing is smoothed.
- ``fit`` (with ``eval.split=val``): :func:`~drpose.inference.smoothing.choose_smoother` picks, on the reported
  reduction (``j_agg``; ``initial`` for a predictor checkpoint), the Savitzky-Golay or One-Euro setting with the
  lowest frame-wise validation MPJPE, stores it in ``<checkpoint stem>.smooth.json`` and reports it in-sample.
- ``val`` (test split): the stored choice smooths every reduction: ``smooth/<reduction>/{mpjpe, mpjpe_framewise,
  mpjve, mpjve_framewise, accel_error, accel_error_framewise}`` beside the unsmoothed keys.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from drpose.checkpoints.smooth_sidecar import read_smooth_choice, store_smooth_choice
from drpose.checkpoints.stored import StoredCheckpoint
from drpose.errors import UserError
from drpose.evaluation.evaluator import INITIAL, REPORTED, PoseEvaluator
from drpose.inference.smoothing import apply_choice, choose_smoother
from drpose.metrics.pose_error import PoseErrorMetric
from drpose.metrics.temporal import TemporalErrorMetric

SMOOTH_MODES = ("none", "fit", "val")


def check_smooth(mode: str, split: str) -> str:
    """Validate ``eval.smooth`` against the evaluated split: chosen on val, applied on test."""
    if mode not in SMOOTH_MODES:
        raise UserError(f"eval.smooth={mode}: expected one of {', '.join(SMOOTH_MODES)}")
    if mode == "fit" and split != "val":
        raise UserError(f"eval.smooth=fit chooses the smoother on the validation split only: add eval.split=val "
                        f"(got eval.split={split})")
    if mode == "val" and split != "test":
        raise UserError(f"eval.smooth=val applies the validation choice to the test split (got eval.split={split})")
    return mode


def _rows(evaluator: PoseEvaluator, name: str) -> dict[str, np.ndarray]:
    """One reduction's poses (mm) with group, sequence id (clip, camera) and frame, sorted, every process's."""
    metric = evaluator.temporal[name]
    with metric.sync_context():
        rows = metric.sorted_rows()
    out = {k: v.cpu().numpy() for k, v in rows.items()}
    out["sequence"] = out["clip"] * (int(out["view"].max()) + 1) + out["view"]
    return {**out, "pred": out["pred"] * 1000.0, "target": out["target"] * 1000.0}


def _errors(pred: np.ndarray, rows: dict[str, np.ndarray], groups: list[str]) -> dict[str, float]:
    """Action-wise and frame-wise MPJPE, MPJVE and acceleration error (mm) of smoothed poses (mm)."""
    p, t = torch.from_numpy(pred / 1000.0), torch.from_numpy(rows["target"] / 1000.0)
    group = torch.from_numpy(rows["group"])
    pose = PoseErrorMetric(num_groups=len(groups), group_names=groups)
    pose.update(p, t, group)
    res = pose.compute()
    temporal = TemporalErrorMetric(num_groups=len(groups), group_names=groups)
    temporal.update(p, t, group, *(torch.from_numpy(rows[k]) for k in ("clip", "view", "frame")))
    tres = temporal.compute()
    out = {"mpjpe": float(res["mpjpe"]), "mpjpe_framewise": float(res["mpjpe_framewise"])}
    for key in ("mpjve", "accel_error"):
        out[key], out[f"{key}_framewise"] = float(tres[key]), float(tres[f"{key}_framewise"])
    return out


def smooth_results(mode: str, evaluator: PoseEvaluator, ckpt: StoredCheckpoint, fps: float | None,
                   causal: bool, n_samples: int, store: bool = True) -> dict[str, Any]:
    """What ``eval.smooth`` adds to results.json (nothing for ``none``). Every process calls it (the poses
    are gathered); ``store``: this process writes the sidecar (global rank zero)."""
    if mode == "none":
        return {}
    if fps is None:
        raise UserError("eval.smooth: this dataset states no frame rate, which the One-Euro filter needs")
    names = [n for n in (INITIAL, "p_agg", REPORTED) if n in evaluator.temporal and evaluator.temporal[n].update_called]
    try:
        rows = {n: _rows(evaluator, n) for n in names}
        if mode == "fit":
            chosen_on = REPORTED if REPORTED in rows else INITIAL
            r = rows[chosen_on]
            choice = choose_smoother(r["pred"], r["target"], r["sequence"], r["frame"], fps, causal=causal)
            choice = {**choice, "split": "val", "reduction": chosen_on, "n_samples": int(n_samples)}
            path = store_smooth_choice(ckpt.path, ckpt.state_dict, choice) if store else None
            summary = {k: choice[k] for k in ("method", "params", "causal", "fps", "criterion", "reduction")}
            out: dict[str, Any] = {"smooth": {"chosen_on": "val", "file": str(path), **summary,
                                              "note": "smooth/* here are in-sample (the poses it was chosen on)"}}
        else:
            choice = read_smooth_choice(ckpt.path, ckpt.state_dict)
            out = {"smooth": {"chosen_on": "val", **{k: choice[k] for k in ("method", "params", "causal", "fps")}}}
        for name, r in rows.items():
            smoothed = apply_choice(r["pred"], r["sequence"], r["frame"], choice)
            out.update({f"smooth/{name}/{k}": v for k, v in _errors(smoothed, r, evaluator.action_names).items()})
    except UserError:
        raise
    except ValueError as err:  # frames that are not consecutive (data.limit, a test stride): say so
        raise UserError(f"eval.smooth={mode}: {err} (smoothing needs every frame of each clip: no data.limit, "
                        "data.test_stride=1)") from err
    return out
