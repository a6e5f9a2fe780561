"""Smoothing of single-frame predictions after the fact: the baseline a temporal model must beat, and what a
user without a temporal checkpoint gets (docs/temporal.md#smoothed-baseline).

Every smoother has one signature, ``smoother(poses (F, J, C), fps, causal, **params) -> (F, J, C)``, over
the frames of one (clip, camera) sequence in time order; :data:`SMOOTHERS` names them.
:func:`smooth_sequences` applies one to many sequences at once, never across two, and
:func:`choose_smoother` picks a smoother and its parameters on validation predictions, returning the
JSON-able choice that is stored beside a checkpoint as ``refiner.smooth.json`` (:mod:`drpose.checkpoints.smooth_sidecar`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import torch
from scipy.signal import savgol_filter

from drpose.errors import UserError
from drpose.metrics.temporal import acceleration_error, velocity_error

Smoother = Callable[..., np.ndarray]
CRITERIA = ("mpjpe", "mpjve", "accel_error")  # what choose_smoother can minimise (mm, frame-wise)


def savitzky_golay(poses: np.ndarray, fps: float, causal: bool = False, window: int = 9, order: int = 2) -> np.ndarray:
    """Savitzky-Golay filter along time (Savitzky & Golay 1964; scipy.signal.savgol_filter): (F, J, C).

    ``window`` frames (odd), polynomial ``order``; a sequence shorter than the window is filtered with the
    longest odd window it holds, and one of at most ``order`` frames is returned as it is. Centred only.
    """
    if causal:
        raise UserError("the Savitzky-Golay smoother is centred (it uses future frames): use one_euro for causal")
    if window < 1 or window % 2 == 0 or not 0 <= order < window:
        raise UserError(f"savitzky_golay: window must be odd and > order >= 0, got window={window}, order={order}")
    frames = len(poses)
    fit = min(window, frames if frames % 2 else frames - 1)  # the longest odd window the sequence holds
    if fit <= order:
        return np.array(poses, dtype=np.float64)
    return savgol_filter(np.asarray(poses, dtype=np.float64), fit, order, axis=0, mode="interp")  # (F, J, C)


def _one_euro_pass(x: np.ndarray, dt: float, min_cutoff: float, beta: float, d_cutoff: float) -> np.ndarray:
    """One forward pass of the One-Euro filter over (F, ...) scalars, each filtered on its own."""
    def alpha(cutoff: np.ndarray | float) -> np.ndarray | float:
        tau = 1.0 / (2.0 * math.pi * cutoff)  # time constant of the first-order low-pass
        return 1.0 / (1.0 + tau / dt)

    out = np.empty_like(x)
    out[0] = x[0]
    speed = np.zeros_like(x[0])  # the filtered derivative, (...)
    a_d = alpha(d_cutoff)
    for f in range(1, len(x)):
        speed = a_d * (x[f] - out[f - 1]) / dt + (1.0 - a_d) * speed  # low-passed derivative
        a = alpha(min_cutoff + beta * np.abs(speed))  # faster motion -> higher cutoff -> less lag
        out[f] = a * x[f] + (1.0 - a) * out[f - 1]
    return out


def one_euro(poses: np.ndarray, fps: float, causal: bool = True, min_cutoff: float = 1.0, beta: float = 0.0,
             d_cutoff: float = 1.0) -> np.ndarray:
    """One-Euro filter (Casiez, Roussel & Vogel, CHI 2012) per coordinate along time: (F, J, C).

    Cutoffs in Hz, ``beta`` in 1/(pose units): the cutoff is ``min_cutoff + beta |dx/dt|``. ``causal``: the
    filter as published, each output from the frames up to it; otherwise a forward pass followed by a
    backward pass over its output (zero phase lag, uses future frames).
    """
    if not (fps > 0 and min_cutoff > 0 and d_cutoff > 0 and beta >= 0):
        raise UserError(f"one_euro: need fps, min_cutoff, d_cutoff > 0 and beta >= 0, got fps={fps}, "
                        f"min_cutoff={min_cutoff}, d_cutoff={d_cutoff}, beta={beta}")
    x = np.asarray(poses, dtype=np.float64)  # (F, J, C)
    if len(x) == 0:
        return x.copy()
    out = _one_euro_pass(x, 1.0 / fps, min_cutoff, beta, d_cutoff)  # (F, J, C)
    if not causal:
        out = _one_euro_pass(out[::-1], 1.0 / fps, min_cutoff, beta, d_cutoff)[::-1]
    return np.ascontiguousarray(out)


SMOOTHERS: dict[str, Smoother] = {"savgol": savitzky_golay, "one_euro": one_euro}

# The candidates choose_smoother tries by default (windows in frames at 50 fps; cutoffs in Hz, beta in 1/m).
DEFAULT_GRID: dict[str, list[dict[str, Any]]] = {
    "savgol": [{"window": w, "order": o} for w in (5, 9, 15, 21, 31, 45) for o in (2, 3) if o < w],
    "one_euro": [{"min_cutoff": c, "beta": b} for c in (0.5, 1.0, 2.0, 4.0, 8.0) for b in (0.0, 0.5, 2.0, 8.0)],
}


def smooth_sequences(poses: np.ndarray, sequence: np.ndarray, frame: np.ndarray, method: str, fps: float,
                     causal: bool = False, **params: Any) -> np.ndarray:
    """``SMOOTHERS[method]`` on poses (N, J, C) per sequence id (N,), in frame order (N,), never across two
    sequences; the result is in the input's row order: (N, J, C). Frames of a sequence must be distinct."""
    if method not in SMOOTHERS:
        raise UserError(f"unknown smoother {method!r}; available: {sorted(SMOOTHERS)}")
    poses = np.asarray(poses, dtype=np.float64)
    sequence, frame = np.asarray(sequence), np.asarray(frame)
    if not (len(poses) == len(sequence) == len(frame)):
        raise ValueError(f"smooth_sequences: {len(poses)} poses, {len(sequence)} sequence ids, {len(frame)} frames")
    order = np.lexsort((frame, sequence))  # by sequence, then frame
    out = np.empty_like(poses)
    bounds = np.flatnonzero(np.diff(sequence[order])) + 1
    for rows in np.split(order, bounds):
        if len(np.unique(frame[rows])) != len(rows):
            raise ValueError(f"smooth_sequences: sequence {sequence[rows[0]]} holds a frame twice")
        out[rows] = SMOOTHERS[method](poses[rows], fps, causal, **params)  # (F, J, C)
    return out


def smoothness_errors(pred: np.ndarray, target: np.ndarray, sequence: np.ndarray,
                      frame: np.ndarray) -> dict[str, float]:
    """Frame-wise MPJPE, MPJVE and acceleration error (units of the poses) over sequences of consecutive frames."""
    order = np.lexsort((frame, sequence))
    p, t = torch.as_tensor(pred[order]), torch.as_tensor(target[order])  # (N, J, C)
    seq, fr = sequence[order], frame[order]
    sums = {"mpjve": 0.0, "accel_error": 0.0}
    counts = {"mpjve": 0, "accel_error": 0}
    for rows in np.split(np.arange(len(seq)), np.flatnonzero(np.diff(seq)) + 1):
        if np.any(np.diff(fr[rows]) != 1):
            raise ValueError(f"smoothness_errors: the frames of sequence {seq[rows[0]]} are not consecutive")
        for name, fn in (("mpjve", velocity_error), ("accel_error", acceleration_error)):
            terms = fn(p[rows], t[rows])  # (F-1,) or (F-2,)
            sums[name] += float(terms.sum())
            counts[name] += len(terms)
    mpjpe = float(torch.linalg.vector_norm(p - t, dim=-1).mean())
    return {"mpjpe": mpjpe, **{k: sums[k] / counts[k] if counts[k] else float("nan") for k in sums}}


def choose_smoother(pred: np.ndarray, target: np.ndarray, sequence: np.ndarray, frame: np.ndarray, fps: float,
                    causal: bool = False, criterion: str = "mpjpe",
                    grid: Mapping[str, Sequence[Mapping[str, Any]]] | None = None) -> dict[str, Any]:
    """The smoother and parameters with the lowest frame-wise ``criterion`` on (validation) poses (N, J, C)
    in mm: a JSON-able dict {method, params, causal, fps, criterion, value, unsmoothed, tried}. Causal
    choices only consider smoothers that accept ``causal=True``. Never call it on test predictions."""
    if criterion not in CRITERIA:
        raise UserError(f"choose_smoother: criterion must be one of {list(CRITERIA)}, got {criterion!r}")
    grid = DEFAULT_GRID if grid is None else grid
    unknown = sorted(set(grid) - set(SMOOTHERS))
    if unknown:
        raise UserError(f"choose_smoother: unknown smoother(s) {unknown}; available: {sorted(SMOOTHERS)}")
    tried = []
    for method, candidates in grid.items():
        if causal and method == "savgol":
            continue  # centred only
        for params in candidates:
            smoothed = smooth_sequences(pred, sequence, frame, method, fps, causal, **params)
            tried.append({"method": method, "params": dict(params),
                          **smoothness_errors(smoothed, target, sequence, frame)})
    if not tried:
        raise UserError(f"choose_smoother: no candidate in the grid {sorted(grid)} works with causal={causal}")
    best = min(tried, key=lambda r: r[criterion])
    return {"method": best["method"], "params": best["params"], "causal": bool(causal), "fps": float(fps),
            "criterion": criterion, "value": best[criterion],
            "unsmoothed": smoothness_errors(np.asarray(pred, np.float64), target, sequence, frame), "tried": tried}


def apply_choice(poses: np.ndarray, sequence: np.ndarray, frame: np.ndarray, choice: Mapping[str, Any]) -> np.ndarray:
    """Smooth poses (N, J, C) per sequence with a stored choice: (N, J, C)."""
    return smooth_sequences(poses, sequence, frame, choice["method"], choice["fps"], choice["causal"],
                            **choice["params"])


def at_rate(choice: Mapping[str, Any], fps: float) -> dict[str, Any]:
    """A stored choice for poses at another frame rate: One-Euro's cutoffs are in Hz and carry over as they
    are; a Savitzky-Golay window keeps its length in seconds (rounded up to an odd number of frames longer
    than its order)."""
    out = {**choice, "fps": float(fps), "params": dict(choice["params"])}
    if choice["method"] == "savgol":
        order = int(choice["params"].get("order", 2))
        frames = int(round(choice["params"]["window"] * fps / choice["fps"]))
        odd = lambda n: n if n % 2 else n + 1  # noqa: E731
        out["params"]["window"] = max(odd(frames), odd(order + 1))  # the shortest window of this order
    return out


def smooth_runs(poses: np.ndarray, valid: np.ndarray, choice: Mapping[str, Any]) -> np.ndarray:
    """A stored choice on one sequence of frames (N, J, C) in which invalid frames (N,) break it into runs of
    valid ones (each smoothed alone; a run of one frame stays as it is); invalid frames are left as they are."""
    out = np.array(poses, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    run = np.cumsum(~valid)  # (N,) a new id after every invalid frame
    keep = np.flatnonzero(valid)
    if len(keep):
        out[keep] = apply_choice(out[keep], run[keep], keep, choice)
    return out
