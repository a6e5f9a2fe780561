"""The DDIM step to stop at, chosen on the validation split (``sampler.stop``), never on the test set.

- ``last`` (default): every number is the last sampling step's.
- ``fit`` (with ``eval.split=val``): for each reduction (``p_agg``, ``j_agg``) the step whose y0-prediction
  has the lowest action-wise validation MPJPE (earliest on ties) is chosen from the per-step curves and
  stored in ``<checkpoint stem>.stop.json`` beside the checkpoint (:mod:`drpose.checkpoints.stop_sidecar`).
- ``val`` (test split): the stored steps of this checkpoint and sampler setting are applied: results get
  ``val_stop/<reduction>/mpjpe`` (and ``_framewise``, ``/step``) beside the plain last-step keys.

The public DRPose code instead reports the step with the lowest *test* error of each table cell.
"""

from __future__ import annotations

from typing import Any

from drpose.checkpoints.stop_sidecar import read_stop_entry, setting, store_stop_entry
from drpose.checkpoints.stored import StoredCheckpoint

STOPS = ("last", "fit", "val")
STOP_REDUCTIONS = ("p_agg", "j_agg")
RULE = "lowest action-wise validation MPJPE of the per-step curve (earliest step on ties), eval.split=val"


def check_stop(stop: str, split: str) -> str:
    """Validate ``sampler.stop`` against the evaluated split: choices are made on val, applied on test."""
    if stop not in STOPS:
        raise ValueError(f"sampler.stop={stop!r}: expected one of {list(STOPS)}")
    if stop == "fit" and split != "val":
        raise ValueError(f"sampler.stop=fit chooses the step on the validation split only: add eval.split=val "
                         f"(got eval.split={split})")
    if stop == "val" and split != "test":
        raise ValueError(f"sampler.stop=val applies the validation choice to the test split (got eval.split={split})")
    return stop


def choose_step(curve: list[float]) -> int:
    """1-based step with the lowest error (the earliest of equal minima)."""
    if not curve:
        raise ValueError("choose_step: empty per-step curve")
    best = min(curve)
    return curve.index(best) + 1


def fit(results: dict[str, Any], ckpt: StoredCheckpoint, sampler: dict[str, Any]) -> dict[str, Any]:
    """Choose the steps from validation results (per-step curves) and store them; returns the entry."""
    if results.get("split") != "val":
        raise ValueError(f"stopping.fit: results of split {results.get('split')!r}; the choice is made on 'val' only")
    steps = {}
    for red in STOP_REDUCTIONS:
        curve = results.get(f"per_step/{red}/mpjpe")
        if curve is None:
            raise KeyError(f"stopping.fit: no per-step curve 'per_step/{red}/mpjpe' in the results")
        s = choose_step(list(curve))
        steps[red] = {"step": s, "val_mpjpe": float(curve[s - 1]), "last_step_val_mpjpe": float(curve[-1])}
    entry = {**setting(sampler), "seed": int(sampler.get("seed", 0)), "split": "val",
             "n_samples": int(results["n_samples"]), "rule": RULE, "steps": steps}
    path = store_stop_entry(ckpt.path, ckpt.state_dict, entry)
    return {"stop": {"chosen_on": "val", "file": str(path), **entry}}


def apply(results: dict[str, Any], ckpt: StoredCheckpoint, sampler: dict[str, Any]) -> dict[str, Any]:
    """Test results at the validation-chosen steps (read from the per-step curves), as new keys."""
    entry = read_stop_entry(ckpt.path, ckpt.state_dict, sampler)
    out: dict[str, Any] = {"stop": {"chosen_on": "val", **entry}}
    for red in STOP_REDUCTIONS:
        s = int(entry["steps"][red]["step"])
        for key in ("mpjpe", "mpjpe_framewise"):
            out[f"val_stop/{red}/{key}"] = float(results[f"per_step/{red}/{key}"][s - 1])
        out[f"val_stop/{red}/step"] = s
    return out


def stop_results(stop: str, results: dict[str, Any], ckpt: StoredCheckpoint, sampler: dict[str, Any]) -> dict[str, Any]:
    """What ``sampler.stop`` adds to results.json (nothing for ``last``)."""
    if stop == "fit":
        return fit(results, ckpt, sampler)
    if stop == "val":
        return apply(results, ckpt, sampler)
    return {}
