"""Uncertainty of the reported pose from the spread of its H hypotheses: the predictive distribution, its
calibration error, rank correlation with the error, and sparsification (docs/uncertainty.md).

Predictive distribution: per joint, an isotropic 3D Gaussian centred on the reported pose,
``N(pose_j, (s_j sigma_j)^2 I_3)``, where ``sigma_j`` is the unbiased per-coordinate standard deviation
of the H hypotheses around their mean (pooled over x, y, z: ``sum_h ||y_hj - mean_j||^2 / (3 (H - 1))``)
and ``s_j`` the calibration scale (1 when uncalibrated). With the spread ``hypotheses+flip`` (the default,
:data:`SPREADS`), ``sigma_j^2`` also holds the disagreement of the frozen predictor's two flip passes, taken as a
two-member ensemble: ``sigma_j^2 = sigma_hyp,j^2 + ||f(x)_j - flip(f(flip x))_j||^2 / 6`` (the unbiased
per-coordinate variance of two values, pooled over x, y, z; the law of total variance over the passes). The
diffusion hypotheses see both passes averaged at every step, so that disagreement never reaches their spread.
The error radius over sigma then follows a chi
distribution with 3 degrees of freedom, so each joint gets a continuous probability integral transform
``u = F_chi3(err / (s sigma))``: the confidence level of the smallest ball around the pose that holds the
ground truth. Quantile calibration (Kuleshov et al. 2018, "Accurate uncertainties for deep learning
using calibrated regression"; used for pose by Pierzchlewicz et al. 2022, arXiv 2210.11179) compares,
for each level p of a fixed grid, the observed share of joints with ``u <= p`` with p; the ECE is the
mean absolute gap. Because u is continuous, the grid does not depend on H.

A calibration may replace the chi-3 shape by a **radius map**: the quantiles ``q_0 = 0 <= q_1 <= ... <= q_K``
of the normalised error ``r = err / (s sigma)`` at levels ``k / K`` on the validation split. Then
``u = G(r)``, with G the piecewise-linear interpolation of the levels over the knots (0 below, 1 beyond
``q_K``): Kuleshov et al.'s recalibration map, learnt on the normalised radius, which is also split
conformal prediction with the normalised score ``r`` (Papadopoulos et al. 2008; Lei et al. 2018): if the
validation and test joints are exchangeable, the ball of radius ``s sigma q_k`` holds the truth with
probability ``k / K`` up to the knots' sampling error.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torchmetrics import Metric
from torchmetrics.utilities import dim_zero_cat

# Confidence levels p = 0.01, 0.02, ..., 0.99 of the reliability curve and the ECE.
CONFIDENCE_LEVELS = tuple(m / 100 for m in range(1, 100))
# Sparsification: discard fractions 0, 1/100, ..., 99/100 (left Riemann sum of the AUSE over [0, 1)).
SPARSIFICATION_STEPS = 100
# Smallest sigma (mm) used in a ratio: identical hypotheses would otherwise divide by zero.
MIN_SIGMA_MM = 1e-3


def hypothesis_sigma(hyps: torch.Tensor) -> torch.Tensor:
    """Unbiased per-coordinate std of H >= 2 hypotheses (B, H, J, 3) around their mean, pooled over xyz: (B, J)."""
    if hyps.ndim != 4 or hyps.shape[-1] != 3:
        raise ValueError(f"hypothesis_sigma: hyps must have shape (B, H, J, 3), got {tuple(hyps.shape)}")
    h = hyps.shape[1]
    if h < 2:
        raise ValueError(f"hypothesis_sigma: needs H >= 2 hypotheses for a spread, got H={h}")
    dev = hyps - hyps.mean(dim=1, keepdim=True)  # (B, H, J, 3)
    return (dev.pow(2).sum(dim=(1, 3)) / (3 * (h - 1))).sqrt()  # (B, J)


def flip_sigma(flip_gap: torch.Tensor) -> torch.Tensor:
    """Per-coordinate std of the predictor's two flip passes per joint: ||f(x) - flip f(flip x)|| / sqrt 6 for
    the gap (B, J, 3) between them: (B, J) (the :func:`hypothesis_sigma` of those two poses)."""
    if flip_gap.ndim != 3 or flip_gap.shape[-1] != 3:
        raise ValueError(f"flip_sigma: flip_gap must have shape (B, J, 3), got {tuple(flip_gap.shape)}")
    return torch.linalg.vector_norm(flip_gap, dim=-1) / math.sqrt(6.0)


# Spread name -> sigma (N, J) from the hypotheses' sigma and the flip passes' sigma (docs/uncertainty.md).
SPREADS = {
    "hypotheses": lambda hyp, flip: hyp,
    "hypotheses+flip": lambda hyp, flip: (hyp.pow(2) + flip.pow(2)).sqrt(),
}
# The same in words (results.json's uncertainty/definition).
SPREAD_DEFINITIONS = {
    "hypotheses": "the unbiased per-coordinate std of the H hypotheses around their mean",
    "hypotheses+flip": "sqrt(the H hypotheses' unbiased per-coordinate variance around their mean + the predictor's "
                       "flip passes' variance ||f(x) - flip f(flip x)||^2 / 6)",
}
DEFAULT_SPREAD = "hypotheses+flip"  # chosen on the CMU validation person (docs/results.md#uncertainty)


def spread_sigma(sigma_hypotheses: torch.Tensor, sigma_flip: torch.Tensor, spread: str) -> torch.Tensor:
    """The predictive sigma of spread ``spread`` (a key of :data:`SPREADS`) from its two parts, same shape."""
    if spread not in SPREADS:
        raise ValueError(f"unknown uncertainty spread {spread!r}; expected one of {sorted(SPREADS)}")
    return SPREADS[spread](sigma_hypotheses, sigma_flip)


def chi3_cdf(r: torch.Tensor) -> torch.Tensor:
    """CDF of the chi distribution with 3 degrees of freedom: erf(r / sqrt 2) - sqrt(2 / pi) r exp(-r^2 / 2)."""
    r = r.clamp_min(0)
    return torch.erf(r / math.sqrt(2.0)) - math.sqrt(2.0 / math.pi) * r * torch.exp(-0.5 * r * r)


def chi3_quantile(p: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`chi3_cdf` for p in (0, 1), by bisection (float64)."""
    lo, hi = torch.zeros_like(p, dtype=torch.float64), torch.full_like(p, 12.0, dtype=torch.float64)
    for _ in range(60):
        mid = (lo + hi) / 2
        below = chi3_cdf(mid) < p
        lo, hi = torch.where(below, mid, lo), torch.where(below, hi, mid)
    return (lo + hi) / 2


def _check_map(radius_map: torch.Tensor) -> torch.Tensor:
    q = torch.as_tensor(radius_map, dtype=torch.float64)
    if q.ndim != 1 or q.numel() < 2 or not bool(torch.isfinite(q).all()) or float(q[0]) != 0.0 \
            or bool((q[1:] < q[:-1]).any()):
        raise ValueError("radius map: expected >= 2 finite, non-decreasing knots starting at 0")
    return q


def radius_map_cdf(r: torch.Tensor, radius_map: torch.Tensor) -> torch.Tensor:
    """G(r): the levels k / K interpolated linearly over the knots q_0..q_K of ``radius_map`` (0 below, 1 beyond)."""
    q = _check_map(radius_map).to(r.device)
    k = q.numel() - 1
    r = r.to(torch.float64).clamp_min(0)
    hi = torch.searchsorted(q, r.contiguous(), right=True).clamp(1, k)  # first knot > r (k beyond the last)
    q0, q1 = q[hi - 1], q[hi]
    frac = torch.where(q1 > q0, (r - q0) / (q1 - q0).clamp_min(1e-300), torch.ones_like(r))
    return ((hi - 1 + frac.clamp(0, 1)) / k).clamp(0, 1)


def pit(error: torch.Tensor, sigma: torch.Tensor, radius_map: torch.Tensor | None = None) -> torch.Tensor:
    """Probability integral transform of each joint's error radius: F_chi3(err / sigma) under N(pose, sigma^2 I_3),
    or G(err / sigma) with a radius map. In [0, 1]."""
    r = error / sigma.clamp_min(MIN_SIGMA_MM)
    return chi3_cdf(r) if radius_map is None else radius_map_cdf(r, radius_map)


def error_radius(sigma: torch.Tensor, p: float, radius_map: torch.Tensor | None = None) -> torch.Tensor:
    """The radius of the ball that holds the truth with probability p (0 < p < 1): sigma x F_chi3^-1(p), or
    sigma x G^-1(p) with a radius map."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"error_radius: p must lie in (0, 1), got {p}")
    if radius_map is None:
        return sigma * float(chi3_quantile(torch.tensor(p, dtype=torch.float64)))
    q = _check_map(radius_map)
    k = q.numel() - 1
    i = min(int(p * k), k - 1)
    return sigma * float(q[i] + (p * k - i) * (q[i + 1] - q[i]))


def reliability(u: torch.Tensor, levels: tuple[float, ...] = CONFIDENCE_LEVELS) -> torch.Tensor:
    """Observed share of PIT values ``u`` (any shape) at or below each confidence level: (L,)."""
    if u.numel() == 0:
        raise ValueError("reliability: no PIT values")
    flat = u.flatten().to(torch.float64).sort().values
    grid = torch.tensor(levels, dtype=torch.float64, device=flat.device)
    return torch.searchsorted(flat, grid, right=True).to(torch.float64) / flat.numel()


def expected_calibration_error(u: torch.Tensor, levels: tuple[float, ...] = CONFIDENCE_LEVELS) -> torch.Tensor:
    """Quantile-calibration ECE: mean over levels p of |observed share with u <= p - p|, in [0, 1]."""
    grid = torch.tensor(levels, dtype=torch.float64, device=u.device)
    return (reliability(u, levels) - grid).abs().mean()


def per_joint_ece(u: torch.Tensor, levels: tuple[float, ...] = CONFIDENCE_LEVELS) -> torch.Tensor:
    """The mean over joints (columns of PIT values ``u`` (N, J)) of each joint's own ECE."""
    return torch.stack([expected_calibration_error(u[:, j], levels) for j in range(u.shape[1])]).mean()


def gaussian_nll(error: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """Negative log density of each error vector of norm ``error`` under N(0, sigma^2 I_3) (units of error)."""
    s = sigma.clamp_min(MIN_SIGMA_MM)
    return 1.5 * math.log(2 * math.pi) + 3 * torch.log(s) + 0.5 * (error / s) ** 2


def rankdata(x: torch.Tensor) -> torch.Tensor:
    """1-based ranks of a 1-D tensor with ties given their average rank (float64)."""
    if x.ndim != 1:
        raise ValueError(f"rankdata: expected a 1-D tensor, got shape {tuple(x.shape)}")
    values, order = x.sort(stable=True)
    _, inverse, counts = torch.unique_consecutive(values, return_inverse=True, return_counts=True)
    ends = counts.cumsum(0).to(torch.float64)  # last 1-based rank of each tie group
    average = ends - (counts.to(torch.float64) - 1) / 2  # (G,)
    ranks = torch.empty(len(x), dtype=torch.float64, device=x.device)
    ranks[order] = average[inverse]
    return ranks


def spearman(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Spearman rank correlation of two equally shaped tensors (flattened), ties at average ranks."""
    if x.shape != y.shape or x.numel() < 2:
        raise ValueError(f"spearman: need two tensors of one shape with >= 2 values, got {tuple(x.shape)} and {tuple(y.shape)}")
    rx, ry = rankdata(x.flatten()), rankdata(y.flatten())
    rx, ry = rx - rx.mean(), ry - ry.mean()
    den = (rx.pow(2).sum() * ry.pow(2).sum()).sqrt()
    if den == 0:
        raise ValueError("spearman: one of the inputs is constant, so the rank correlation is undefined")
    return (rx * ry).sum() / den


def _removed_sums(error: torch.Tensor, key: torch.Tensor, counts: torch.Tensor) -> torch.Tensor:
    """Sum of the errors of the ``counts`` joints with the largest ``key``; ties share their mean error."""
    key_sorted, order = key.sort(descending=True, stable=True)
    err_sorted = error[order]
    _, inverse, sizes = torch.unique_consecutive(key_sorted, return_inverse=True, return_counts=True)
    group_sum = torch.zeros(len(sizes), dtype=torch.float64, device=error.device).index_add_(0, inverse, err_sorted)
    ends = sizes.cumsum(0)  # (G,) positions after each group
    starts = ends - sizes
    before = group_sum.cumsum(0) - group_sum  # (G,) sum of all earlier groups
    g = torch.searchsorted(ends, counts, right=True).clamp_max(len(sizes) - 1)  # group holding position `count`
    partial = (counts - starts[g]).clamp_min(0).to(torch.float64) * group_sum[g] / sizes[g]
    return torch.where(counts >= len(error), group_sum.sum(), before[g] + partial)


def sparsification(error: torch.Tensor, uncertainty: torch.Tensor,
                   steps: int = SPARSIFICATION_STEPS) -> dict[str, torch.Tensor]:
    """Mean error (units of ``error``) after discarding the most uncertain fraction x = i / steps of joints.

    Returns ``fraction`` (steps,), ``curve`` (by ``uncertainty``, ties discarded at their mean error) and
    ``oracle`` (by the true error): both flattened over all joints given.
    """
    err, unc = error.flatten().to(torch.float64), uncertainty.flatten().to(torch.float64)
    if err.shape != unc.shape or err.numel() == 0:
        raise ValueError(f"sparsification: error and uncertainty need one non-empty shape, got "
                         f"{tuple(error.shape)} and {tuple(uncertainty.shape)}")
    n = err.numel()
    fraction = torch.arange(steps, dtype=torch.float64, device=err.device) / steps
    removed = (fraction * n).floor().to(torch.int64)  # (steps,) < n
    kept = (n - removed).to(torch.float64)
    total = err.sum()
    curve = (total - _removed_sums(err, unc, removed)) / kept
    oracle = (total - _removed_sums(err, err, removed)) / kept
    return {"fraction": fraction, "curve": curve, "oracle": oracle}


def ause(error: torch.Tensor, uncertainty: torch.Tensor, steps: int = SPARSIFICATION_STEPS) -> torch.Tensor:
    """Area between the sparsification curve and the oracle's over x in [0, 1) (units of ``error``)."""
    sp = sparsification(error, uncertainty, steps)
    return (sp["curve"] - sp["oracle"]).mean()


def summarize(sigma: torch.Tensor, error: torch.Tensor, scale: torch.Tensor | float = 1.0,
              baselines: dict[str, torch.Tensor] | None = None,
              radius_map: torch.Tensor | None = None) -> dict[str, Any]:
    """Every uncertainty number of joints (N, J) with spread ``sigma`` and error (same units).

    ``scale`` (float or (J,)) and ``radius_map`` (None: the chi-3 shape) are the calibration. Scalars: ``spearman_joint`` (calibrated uncertainty vs
    error over all joints), ``spearman_joint_raw``, ``spearman_pose`` (per pose: mean uncertainty vs mean
    error), ``ece_raw``, ``ece``, ``ause`` (calibrated uncertainty), ``mean_sigma_raw``, ``mean_sigma``,
    ``mean_error``; ``baseline/<name>/spearman_joint`` and ``.../ause`` for each (N, J) baseline. Curves
    (tensors): ``levels``, ``observed_raw``, ``observed``, and the ``sparsification`` dict.
    """
    if sigma.shape != error.shape or sigma.ndim != 2:
        raise ValueError(f"summarize: sigma and error must both be (N, J), got {tuple(sigma.shape)} and {tuple(error.shape)}")
    sigma, error = sigma.to(torch.float64), error.to(torch.float64)
    s = torch.as_tensor(scale, dtype=torch.float64, device=sigma.device)
    if s.ndim not in (0, 1) or (s.ndim == 1 and s.shape[0] != sigma.shape[1]):
        raise ValueError(f"summarize: scale must be a float or ({sigma.shape[1]},), got shape {tuple(s.shape)}")
    calibrated = sigma * s  # (N, J)
    u_raw, u_cal = pit(error, sigma), pit(error, calibrated, radius_map)
    sp = sparsification(error, calibrated)
    out: dict[str, Any] = {
        "spearman_joint": float(spearman(calibrated, error)),
        "spearman_joint_raw": float(spearman(sigma, error)),
        "spearman_pose": float(spearman(calibrated.mean(1), error.mean(1))),
        "ece_raw": float(expected_calibration_error(u_raw)),
        "ece": float(expected_calibration_error(u_cal)),
        "ause": float((sp["curve"] - sp["oracle"]).mean()),
        "mean_sigma_raw": float(sigma.mean()),
        "mean_sigma": float(calibrated.mean()),
        "mean_error": float(error.mean()),
        "levels": torch.tensor(CONFIDENCE_LEVELS, dtype=torch.float64),
        "observed_raw": reliability(u_raw),
        "observed": reliability(u_cal),
        "sparsification": sp,
    }
    for name, value in (baselines or {}).items():
        value = value.to(torch.float64).expand_as(error)
        out[f"baseline/{name}/spearman_joint"] = float(spearman(value, error))
        out[f"baseline/{name}/ause"] = float(ause(error, value))
    return out


# What UncertaintyMetric gathers per non-root joint (mm); :func:`spread_sigma` combines the two sigmas.
PARTS = ("sigma_hypotheses", "sigma_flip", "error", "root_distance")


class UncertaintyMetric(Metric):
    """Per-joint spreads and error (mm) of the reported pose for every non-root joint, DDP-correct.

    Rank correlation and sparsification need all values, so the states are "cat" states (gathered from
    every process); ``compute()`` returns them sorted by dataset row, so the result does not depend on
    how rows were split. ``mask`` (B,) bool drops DistributedSampler's padding rows, as for
    :class:`~drpose.metrics.pose_error.PoseErrorMetric`. Inputs in metres; ``scale`` turns them into mm.
    """

    is_differentiable = False
    full_state_update = False

    def __init__(self, root: int = 0, scale: float = 1000.0, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.root = int(root)
        self.scale = float(scale)
        for name in (*PARTS, "row"):
            self.add_state(name, default=[], dist_reduce_fx="cat")

    def update(self, hyps: torch.Tensor, pred: torch.Tensor, target: torch.Tensor, row: torch.Tensor,
               flip_gap: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """hyps (B, H, J, 3), reported pose pred, target and the predictor's flip-pass gap f(x) - flip f(flip x)
        (B, J, 3) in metres, dataset row (B,) int."""
        b, _, j, _ = hyps.shape if hyps.ndim == 4 else (None,) * 4
        if b is None or any(t.shape != (b, j, 3) for t in (pred, target, flip_gap)) or row.shape != (b,):
            raise ValueError(f"UncertaintyMetric.update: expected hyps (B, H, J, 3), pred, target and flip_gap "
                             f"(B, J, 3) and row (B,), got {tuple(hyps.shape)}, {tuple(pred.shape)}, "
                             f"{tuple(target.shape)}, {tuple(flip_gap.shape)}, {tuple(row.shape)}")
        keep = torch.ones(b, dtype=torch.bool, device=hyps.device) if mask is None else mask
        joints = [k for k in range(j) if k != self.root]
        hyps, pred, target, flip_gap = (t[keep].to(torch.float64) * self.scale for t in (hyps, pred, target, flip_gap))
        self.sigma_hypotheses.append(hypothesis_sigma(hyps)[:, joints])  # (b, J-1) mm
        self.sigma_flip.append(flip_sigma(flip_gap)[:, joints])  # (b, J-1) mm
        self.error.append(torch.linalg.vector_norm(pred - target, dim=-1)[:, joints])
        self.root_distance.append(torch.linalg.vector_norm(pred - pred[:, self.root : self.root + 1], dim=-1)[:, joints])
        self.row.append(row[keep].to(torch.int64))

    def compute(self) -> dict[str, torch.Tensor]:
        """``sigma_hypotheses``, ``sigma_flip``, ``error``, ``root_distance`` (N, J-1) mm and ``row`` (N,), in
        dataset-row order."""
        if isinstance(self.row, list) and not self.row:
            raise RuntimeError("UncertaintyMetric.compute: no poses were counted (needs H >= 2 hypotheses)")
        row = dim_zero_cat(self.row)
        order = row.argsort(stable=True)
        out = {k: dim_zero_cat(getattr(self, k))[order] for k in PARTS}
        return {**out, "row": row[order]}
