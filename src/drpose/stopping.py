"""The DDIM step to stop at, chosen on the validation split (``sampler.stop``), never on the test set.

- ``last`` (default): every number is the last sampling step's.
- ``fit`` (with ``eval.split=val``): for each reduction (``p_agg``, ``j_agg``) the step whose y0-prediction
  has the lowest action-wise validation MPJPE (earliest on ties) is chosen from the per-step curves and
  stored in ``<checkpoint stem>.stop.json`` beside the checkpoint, one entry per sampler setting (H, K,
  eta, method, flip), with the SHA-256 of the checkpoint's weights.
- ``val`` (test split): the stored steps of this checkpoint and sampler setting are applied: results get
  ``val_stop/<reduction>/mpjpe`` (and ``_framewise``, ``/step``) beside the plain last-step keys.

The public DRPose code instead reports the step with the lowest *test* error of each table cell.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import torch

STOPS = ("last", "fit", "val")
STOP_REDUCTIONS = ("p_agg", "j_agg")
SETTING_KEYS = ("H", "K", "eta", "method", "flip")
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


def sidecar(checkpoint: str | Path) -> Path:
    """``refiner.ckpt`` -> ``refiner.stop.json`` in the same folder."""
    p = Path(checkpoint)
    return p.with_name(f"{p.stem}.stop.json")


def weights_digest(path: str | Path) -> str:
    """SHA-256 of the checkpoint's weights (names, dtypes, shapes, values): metadata edits keep it."""
    from drpose.checkpoint import load_checkpoint

    h = hashlib.sha256()
    for name, value in sorted(load_checkpoint(Path(path))["state_dict"].items()):
        t = value.detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.view(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def setting(sampler: dict[str, Any]) -> dict[str, Any]:
    """The sampler settings a stopping step is specific to."""
    method = sampler.get("method", sampler.get("sampler"))
    return {"H": int(sampler["H"]), "K": int(sampler["K"]), "eta": float(sampler["eta"]), "method": method,
            "flip": bool(sampler["flip"])}


def choose_step(curve: list[float]) -> int:
    """1-based step with the lowest error (the earliest of equal minima)."""
    if not curve:
        raise ValueError("choose_step: empty per-step curve")
    best = min(curve)
    return curve.index(best) + 1


def fit(results: dict[str, Any], checkpoint: str | Path, sampler: dict[str, Any]) -> dict[str, Any]:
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
    path = sidecar(checkpoint)
    stored = json.loads(path.read_text()) if path.is_file() else {}
    digest = weights_digest(checkpoint)
    entries = stored.get("entries", []) if stored.get("weights_sha256") == digest else []
    entries = [e for e in entries if {k: e[k] for k in SETTING_KEYS} != setting(sampler)] + [entry]
    entries.sort(key=lambda e: (e["H"], e["K"]))
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps({"checkpoint": Path(checkpoint).name, "weights_sha256": digest,
                               "entries": entries}, indent=1) + "\n")
    tmp.replace(path)
    return {"stop": {"chosen_on": "val", "file": str(path), **entry}}


def lookup(checkpoint: str | Path, sampler: dict[str, Any]) -> dict[str, Any]:
    """The stored entry of this checkpoint and sampler setting (clear errors when there is none)."""
    path = sidecar(checkpoint)
    hint = (f"choose it first: python eval.py ckpt_path={checkpoint} eval.split=val sampler.stop=fit "
            f"sampler.H={sampler['H']} sampler.K={sampler['K']}")
    if not path.is_file():
        raise FileNotFoundError(f"sampler.stop=val: no {path}; {hint}")
    stored = json.loads(path.read_text())
    if stored.get("weights_sha256") != weights_digest(checkpoint):
        raise ValueError(f"sampler.stop=val: {path} was fitted on another version of {checkpoint}; {hint}")
    want = setting(sampler)
    for entry in stored.get("entries", []):
        if {k: entry[k] for k in SETTING_KEYS} == want:
            if entry.get("split") != "val":
                raise ValueError(f"{path}: entry {want} was not chosen on the validation split")
            return {"file": str(path), **entry}
    have = [{k: e[k] for k in SETTING_KEYS} for e in stored.get("entries", [])]
    raise KeyError(f"sampler.stop=val: {path} has no entry for {want} (it has {have}); {hint}")


def apply(results: dict[str, Any], checkpoint: str | Path, sampler: dict[str, Any]) -> dict[str, Any]:
    """Test results at the validation-chosen steps (read from the per-step curves), as new keys."""
    entry = lookup(checkpoint, sampler)
    out: dict[str, Any] = {"stop": {"chosen_on": "val", **entry}}
    for red in STOP_REDUCTIONS:
        s = int(entry["steps"][red]["step"])
        for key in ("mpjpe", "mpjpe_framewise"):
            out[f"val_stop/{red}/{key}"] = float(results[f"per_step/{red}/{key}"][s - 1])
        out[f"val_stop/{red}/step"] = s
    return out


def stop_results(stop: str, results: dict[str, Any], checkpoint: str | Path, sampler: dict[str, Any]) -> dict[str, Any]:
    """What ``sampler.stop`` adds to results.json (nothing for ``last``)."""
    if stop == "fit":
        return fit(results, checkpoint, sampler)
    if stop == "val":
        return apply(results, checkpoint, sampler)
    return {}
