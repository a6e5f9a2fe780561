"""The uncertainty calibration a checkpoint stores, and its use on new hypotheses (docs/uncertainty.md).

A checkpoint's ``calibration`` is ``{"K<K>": entry}``, one entry per number of sampling steps K (the
spread grows with K), each of plain floats, ints, strings and lists (loads with ``weights_only=True``):
``kind``, ``spread`` (the sigma it scales, a key of :data:`~drpose.metrics.uncertainty.SPREADS`; entries
written before it existed are upgraded in :mod:`drpose.checkpoints.stored`), ``scale`` (one float per non-root
joint), ``radius_map`` (the knots of the error shape, or None for chi-3), ``H``, ``K``, ``method``, ``eta``,
``split``, ``n_poses``, ``folds`` and ``heldout`` (held-out validation ECE, and NLL, of every candidate fit).
The entries are fitted by :mod:`drpose.evaluation.uncertainty`; ``predict.py`` applies them here, without
the test run.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import torch

from drpose.checkpoints.files import save_checkpoint
from drpose.metrics.uncertainty import DEFAULT_SPREAD, error_radius, flip_sigma, hypothesis_sigma, spread_sigma

log = logging.getLogger("drpose")
RADIUS_P = 0.9  # predict.py's uncertainty_radius90: the radius that holds the truth with probability 0.9


def entry_key(sampler: dict[str, Any]) -> str:
    return f"K{int(sampler['K'])}"


def stored_calibration(calibration: dict[str, Any] | None, sampler: dict[str, Any]
                       ) -> tuple[torch.Tensor | None, torch.Tensor | None, str | None, str]:
    """The stored (J-1,) scale, radius map (None: chi-3) and spread for the sampler's K and a description, or
    (None, None, None, why there is none)."""
    key = entry_key(sampler)
    if not calibration:
        return None, None, None, "none: the checkpoint stores no calibration (scale 1)"
    entry = calibration.get(key)
    if entry is None:
        why = f"none: the checkpoint stores calibrations for {sorted(calibration)}, not {key} (scale 1)"
        return None, None, None, why
    for name in ("H", "method", "eta"):  # entries written before the sampler.method rename lack "method"
        if name in sampler and name in entry and entry[name] != sampler[name]:
            log.warning("calibration %s was fitted with %s=%s, this eval uses %s=%s", key, name, entry.get(name), name, sampler[name])
    radius_map = entry.get("radius_map")
    spread = entry["spread"]
    return (torch.tensor(entry["scale"], dtype=torch.float64),
            None if radius_map is None else torch.tensor(radius_map, dtype=torch.float64), spread,
            f"{entry['kind']} of the {spread} spread, fitted on {entry['n_poses']} {entry['split']} poses at "
            f"H={entry['H']}, K={entry['K']}")


def store_calibration(ckpt: dict[str, Any], dst: str | Path, entries: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Write the checkpoint dict ``ckpt`` (as read) to ``dst`` with ``entries`` added to (replacing same-K)
    its calibration; returns the dict written."""
    out = {**ckpt, "calibration": {**(ckpt.get("calibration") or {}), **entries}}
    save_checkpoint(out, dst)
    return out


def joint_uncertainty(hyps: torch.Tensor, flip_gap: torch.Tensor, calibration: dict[str, Any] | None,
                      sampler: dict[str, Any], root: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Calibrated per-joint uncertainty of hypotheses (B, H >= 2, J, 3) with the predictor's flip-pass gap
    (B, J, 3), in their units: (sigma, radius90), each (B, J): the stored scale for the sampler's K times the
    sigma of the stored spread, and the radius of the ball that holds the truth with probability 0.9 under the
    stored shape (without a calibration: scale 1, chi-3, the default spread and a warning; root: 0)."""
    scale, radius_map, spread, note = stored_calibration(calibration, sampler)
    if scale is None:
        log.warning("uncertainty is the raw %s spread: %s", DEFAULT_SPREAD, note)
        scale, spread = torch.ones(hyps.shape[2] - 1, dtype=torch.float64), DEFAULT_SPREAD
    sigma = spread_sigma(hypothesis_sigma(hyps), flip_sigma(flip_gap), spread)  # (B, J)
    joints = [j for j in range(sigma.shape[1]) if j != root]
    out = torch.zeros_like(sigma)
    out[:, joints] = sigma[:, joints] * scale.to(sigma)
    return out, error_radius(out, RADIUS_P, radius_map)
