"""Calibration of the hypotheses' spread: a scale s on sigma (global or per joint), fitted on validation.

The predictive distribution is the isotropic Gaussian of :mod:`drpose.metrics.uncertainty` with sigma
``s * sigma``. Two fits, each global (one s) or per joint (one s_j per joint):

- ``*_ml``: maximum likelihood, closed form ``s^2 = mean(err^2 / (3 sigma^2))`` over the pooled joints;
- ``*_ece``: the s of a log-spaced grid (x1.01 steps over 1e-2 .. 1e3) with the lowest quantile-
  calibration ECE (Kuleshov et al. 2018 recalibrate to the same criterion, with an isotonic map).

:func:`choose_calibration` picks one of the four by the ECE on held-out validation folds (contiguous
blocks of rows, so neighbouring frames of a clip stay in one fold), then refits it on all rows.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch

from drpose.metrics.uncertainty import (
    CONFIDENCE_LEVELS,
    MIN_SIGMA_MM,
    chi3_cdf,
    expected_calibration_error,
    gaussian_nll,
    pit,
)

SCALE_GRID = torch.logspace(-2, 3, 1158, dtype=torch.float64)  # ratio 1.01 between neighbours


def _check(sigma: torch.Tensor, error: torch.Tensor) -> None:
    if sigma.shape != error.shape or sigma.ndim != 2 or sigma.shape[0] < 1:
        raise ValueError(f"calibration: sigma and error must both be (N, J) with N >= 1, "
                         f"got {tuple(sigma.shape)} and {tuple(error.shape)}")


def _ratio2(sigma: torch.Tensor, error: torch.Tensor) -> torch.Tensor:
    return (error.to(torch.float64) / sigma.to(torch.float64).clamp_min(MIN_SIGMA_MM)) ** 2


def fit_global_ml(sigma: torch.Tensor, error: torch.Tensor) -> torch.Tensor:
    """Maximum-likelihood scale, one for all joints: sqrt(mean(err^2 / (3 sigma^2))), (J,) repeated."""
    _check(sigma, error)
    return (_ratio2(sigma, error).mean() / 3).sqrt().expand(sigma.shape[1]).clone()


def fit_per_joint_ml(sigma: torch.Tensor, error: torch.Tensor) -> torch.Tensor:
    """Maximum-likelihood scale per joint: sqrt(mean over poses of err^2 / (3 sigma^2)): (J,)."""
    _check(sigma, error)
    return (_ratio2(sigma, error).mean(0) / 3).sqrt()


def chi3_quantile(p: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`~drpose.metrics.uncertainty.chi3_cdf` for p in (0, 1), by bisection (float64)."""
    lo, hi = torch.zeros_like(p, dtype=torch.float64), torch.full_like(p, 12.0, dtype=torch.float64)
    for _ in range(60):
        mid = (lo + hi) / 2
        below = chi3_cdf(mid) < p
        lo, hi = torch.where(below, mid, lo), torch.where(below, hi, mid)
    return (lo + hi) / 2


def _best_on_grid(sigma: torch.Tensor, error: torch.Tensor) -> torch.Tensor:
    """The grid scale with the lowest ECE of these joints (any shape).

    u = F(r / s) <= p exactly when r <= s q_p (r = error / sigma, q_p the chi-3 quantile), so one sort
    of r gives the observed shares at every scale of the grid.
    """
    r = (error / sigma.clamp_min(MIN_SIGMA_MM)).flatten().sort().values
    levels = torch.tensor(CONFIDENCE_LEVELS, dtype=torch.float64)
    edges = SCALE_GRID[:, None] * chi3_quantile(levels)[None, :]  # (S, L)
    observed = torch.searchsorted(r, edges.contiguous(), right=True).to(torch.float64) / r.numel()
    return SCALE_GRID[(observed - levels).abs().mean(1).argmin()]


def fit_global_ece(sigma: torch.Tensor, error: torch.Tensor) -> torch.Tensor:
    """The grid scale with the lowest ECE over all joints, (J,) repeated."""
    _check(sigma, error)
    return _best_on_grid(sigma.to(torch.float64), error.to(torch.float64)).expand(sigma.shape[1]).clone()


def fit_per_joint_ece(sigma: torch.Tensor, error: torch.Tensor) -> torch.Tensor:
    """Per joint, the grid scale with the lowest ECE of that joint's errors: (J,)."""
    _check(sigma, error)
    s, e = sigma.to(torch.float64), error.to(torch.float64)
    return torch.stack([_best_on_grid(s[:, j], e[:, j]) for j in range(s.shape[1])])


# Name -> fit of a (J,) scale from validation sigma and error (N, J).
CALIBRATORS: dict[str, Callable[[torch.Tensor, torch.Tensor], torch.Tensor]] = {
    "global_ml": fit_global_ml,
    "per_joint_ml": fit_per_joint_ml,
    "global_ece": fit_global_ece,
    "per_joint_ece": fit_per_joint_ece,
}


def heldout_scores(sigma: torch.Tensor, error: torch.Tensor, folds: int = 2) -> dict[str, dict[str, float]]:
    """Per calibrator: mean ECE and mean NLL (per joint, nats, mm units) on each held-out contiguous fold."""
    _check(sigma, error)
    n = sigma.shape[0]
    if folds < 2 or n < folds:
        raise ValueError(f"heldout_scores: need 2 <= folds <= rows, got folds={folds} for {n} rows")
    bounds = torch.linspace(0, n, folds + 1).round().long().tolist()
    scores: dict[str, dict[str, float]] = {}
    for name, fit in CALIBRATORS.items():
        ece = nll = 0.0
        for k in range(folds):
            test = torch.zeros(n, dtype=torch.bool)
            test[bounds[k] : bounds[k + 1]] = True
            scale = fit(sigma[~test], error[~test])  # (J,)
            cal = sigma[test].to(torch.float64) * scale
            ece += float(expected_calibration_error(pit(error[test], cal))) / folds
            nll += float(gaussian_nll(error[test].to(torch.float64), cal).mean()) / folds
        scores[name] = {"ece": ece, "nll": nll}
    return scores


def choose_calibration(sigma: torch.Tensor, error: torch.Tensor, folds: int = 2) -> dict[str, Any]:
    """The calibrator with the lowest held-out ECE, refitted on all rows (plain floats and lists).

    Returns ``kind``, ``scale`` (J floats), ``heldout`` ({kind: {"ece", "nll"}}) and ``n_poses``.
    """
    scores = heldout_scores(sigma, error, folds)
    kind = min(scores, key=lambda k: scores[k]["ece"])
    scale = CALIBRATORS[kind](sigma, error)
    return {"kind": kind, "scale": [float(v) for v in scale], "heldout": scores, "folds": folds,
            "n_poses": int(sigma.shape[0])}
