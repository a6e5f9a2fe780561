"""Calibration of the hypotheses' spread, fitted on validation: a scale s on sigma (global or per joint),
optionally followed by a radius map (the shape of the error distribution).

The predictive distribution is that of :mod:`drpose.metrics.uncertainty` with sigma ``s * sigma``. Two
fits of the scale, each global (one s) or per joint (one s_j per joint):

- ``*_ml``: maximum likelihood, closed form ``s^2 = mean(err^2 / (3 sigma^2))`` over the pooled joints;
- ``*_ece``: the s of a log-spaced grid (x1.01 steps over 1e-2 .. 1e3) with the lowest quantile-
  calibration ECE of the Gaussian.

Each of the four comes with the chi-3 shape or with a radius map (kind ``<scale>+map``): the quantiles of
``err / (s sigma)`` at :data:`MAP_KNOTS` levels on the validation joints, which makes the calibration
exact on them whatever the shape (Kuleshov et al. 2018 recalibrate the same way, with an isotonic map).
A Gaussian cannot be calibrated when the ratio err / sigma is spread wider than chi-3 (a spread that
ranks errors imperfectly): on CMU the best scale, fitted on the test joints themselves, leaves an ECE of
0.08 (docs/results.md). :func:`choose_calibration` picks one of the eight by the per-joint ECE on held-out
validation folds (contiguous blocks of rows, so neighbouring frames of a clip stay in one fold), then
refits it on all rows.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch

from drpose.metrics.uncertainty import (
    CONFIDENCE_LEVELS,
    MIN_SIGMA_MM,
    chi3_quantile,
    expected_calibration_error,
    gaussian_nll,
    per_joint_ece,
    pit,
)

MAP_KNOTS = 200  # a radius map has knots at levels 0, 1/200, ..., 1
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


def fit_radius_map(sigma: torch.Tensor, error: torch.Tensor, scale: torch.Tensor, knots: int = MAP_KNOTS) -> torch.Tensor:
    """Quantiles (knots + 1,) of r = err / (scale sigma) over all joints at levels 0, 1/knots, ..., 1, with
    the first knot 0 (:func:`~drpose.metrics.uncertainty.radius_map_cdf` reads them)."""
    _check(sigma, error)
    r = (error.to(torch.float64) / (sigma.to(torch.float64) * scale.to(torch.float64)).clamp_min(MIN_SIGMA_MM)).flatten()
    q = torch.quantile(r, torch.linspace(0, 1, knots + 1, dtype=torch.float64))
    q[0] = 0.0
    return q.cummax(0).values


def fit(kind: str, sigma: torch.Tensor, error: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
    """The (J,) scale and the radius map (None for the chi-3 shape) of calibration ``kind`` on these joints."""
    name, _, shape = kind.partition("+")
    if name not in CALIBRATORS or shape not in ("", "map"):
        raise ValueError(f"unknown calibration kind {kind!r}; expected one of {KINDS}")
    scale = CALIBRATORS[name](sigma, error)
    return scale, (fit_radius_map(sigma, error, scale) if shape == "map" else None)


KINDS = tuple(k for name in CALIBRATORS for k in (name, f"{name}+map"))


def heldout_scores(sigma: torch.Tensor, error: torch.Tensor, folds: int = 2) -> dict[str, dict[str, float]]:
    """Per calibration kind, means over held-out contiguous folds: ``ece`` (all joints pooled), ``ece_joint``
    (the mean of each joint's own ECE) and, for chi-3 shapes, ``nll`` (Gaussian NLL per joint, nats, mm units).

    ``ece_joint`` is the selection criterion: a pooled ECE cannot see one map calibrating joints that are
    over- and under-confident in turn."""
    _check(sigma, error)
    n = sigma.shape[0]
    if folds < 2 or n < folds:
        raise ValueError(f"heldout_scores: need 2 <= folds <= rows, got folds={folds} for {n} rows")
    bounds = torch.linspace(0, n, folds + 1).round().long().tolist()
    scores: dict[str, dict[str, float]] = {}
    for kind in KINDS:
        ece = ece_joint = nll = 0.0
        for k in range(folds):
            test = torch.zeros(n, dtype=torch.bool)
            test[bounds[k] : bounds[k + 1]] = True
            scale, radius_map = fit(kind, sigma[~test], error[~test])
            cal = sigma[test].to(torch.float64) * scale
            u = pit(error[test], cal, radius_map)  # (n_k, J)
            ece += float(expected_calibration_error(u)) / folds
            ece_joint += float(per_joint_ece(u)) / folds
            if radius_map is None:
                nll += float(gaussian_nll(error[test].to(torch.float64), cal).mean()) / folds
        scores[kind] = {"ece": ece, "ece_joint": ece_joint, **({} if radius_map is not None else {"nll": nll})}
    return scores


def choose_calibration(sigma: torch.Tensor, error: torch.Tensor, folds: int = 2) -> dict[str, Any]:
    """The calibration kind with the lowest held-out per-joint ECE, refitted on all rows (plain floats and lists).

    Returns ``kind``, ``scale`` (J floats), ``radius_map`` (MAP_KNOTS + 1 floats, or None for the chi-3
    shape), ``heldout`` ({kind: {"ece", "ece_joint"[, "nll"]}}), ``folds`` and ``n_poses``.
    """
    scores = heldout_scores(sigma, error, folds)
    kind = min(scores, key=lambda k: scores[k]["ece_joint"])
    scale, radius_map = fit(kind, sigma, error)
    return {"kind": kind, "scale": [float(v) for v in scale],
            "radius_map": None if radius_map is None else [float(v) for v in radius_map],
            "heldout": scores, "folds": folds, "n_poses": int(sigma.shape[0])}
