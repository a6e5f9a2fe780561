"""The missing-joint policy: joints missing or below a confidence threshold are interpolated over time (or,
``causal``, the last seen value held: no future frame is read), and frames with too many of them are marked
invalid (``docs/keypoints.md``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drpose.geometry.skeleton import NUM_JOINTS

DEFAULT_CONF_THRESHOLD = 0.3
DEFAULT_MAX_MISSING_SHARE = 0.5


@dataclass(frozen=True)
class FilledKeypoints:
    """Keypoints with missing joints interpolated over time, and what was missing."""

    xy: np.ndarray  # (N, 17, 2) pixels
    missing: np.ndarray  # (N, 17) bool: joint missing or below the confidence threshold in the input
    valid: np.ndarray  # (N,) bool: frame usable (few enough joints missing, every joint recoverable)


def fill_missing(
    kp: np.ndarray,
    conf: np.ndarray,
    threshold: float = DEFAULT_CONF_THRESHOLD,
    max_missing_share: float = DEFAULT_MAX_MISSING_SHARE,
    times: np.ndarray | None = None,
    causal: bool = False,
) -> FilledKeypoints:
    """Fill joints with ``conf < threshold`` (or NaN conf / coordinates) from the same joint over time.

    Linear interpolation between the nearest valid frames (``times``, default the frame index); before the
    first or after the last valid frame the nearest valid value is held. A frame is invalid when more than
    ``max_missing_share`` of its joints were missing, or when some joint is missing in every frame.

    ``causal``: each frame is filled from itself and earlier frames only: a missing joint holds its last
    present value; before the joint's first present frame it is left as given and the frame is invalid
    (some joint missing in every frame so far). No output of a frame depends on a later frame.
    """
    kp = np.asarray(kp, dtype=np.float64)
    conf = np.asarray(conf, dtype=np.float64)
    if kp.ndim != 3 or kp.shape[1:] != (NUM_JOINTS, 2):
        raise ValueError(f"fill_missing: kp must have shape (N, 17, 2), found {kp.shape}")
    if conf.shape != kp.shape[:2]:
        raise ValueError(f"fill_missing: conf must have shape {kp.shape[:2]}, found {conf.shape}")
    if not 0.0 <= max_missing_share <= 1.0:
        raise ValueError(f"fill_missing: max_missing_share must be in [0, 1], found {max_missing_share}")
    if not np.isfinite(threshold):
        raise ValueError(f"fill_missing: threshold must be a finite number, found {threshold}")
    n = len(kp)
    times = np.arange(n, dtype=np.float64) if times is None else np.asarray(times, dtype=np.float64)
    if times.shape != (n,) or not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
        raise ValueError(f"fill_missing: times must be {n} finite, strictly increasing values")
    missing = ~(conf >= threshold) | ~np.all(np.isfinite(kp), axis=-1)  # (N, 17); NaN conf compares False
    if causal:
        return _hold_last(kp, missing, max_missing_share)
    out = kp.copy()
    for j in np.flatnonzero(missing.any(axis=0)):
        good = ~missing[:, j]
        if not good.any():
            continue  # nothing to interpolate from: every frame is flagged invalid below
        for c in range(2):
            out[~good, j, c] = np.interp(times[~good], times[good], kp[good, j, c])
    unrecoverable = missing.all(axis=0).any()
    valid = (missing.mean(axis=1) <= max_missing_share) & ~unrecoverable
    return FilledKeypoints(xy=out, missing=missing, valid=valid)


def _hold_last(kp: np.ndarray, missing: np.ndarray, max_missing_share: float) -> FilledKeypoints:
    """:func:`fill_missing`'s causal policy: each missing joint takes its last present value."""
    frames = np.arange(len(kp))[:, None]  # (N, 1)
    last = np.maximum.accumulate(np.where(missing, -1, frames), axis=0)  # (N, 17) last present frame, -1: none yet
    seen = last >= 0
    out = kp.copy()
    f, j = np.nonzero(missing & seen)
    out[f, j] = kp[last[f, j], j]
    valid = (missing.mean(axis=1) <= max_missing_share) & seen.all(axis=1)
    return FilledKeypoints(xy=out, missing=missing, valid=valid)


def fill_absent_frames(
    kp: np.ndarray,
    conf: np.ndarray,
    present: np.ndarray,
    threshold: float = DEFAULT_CONF_THRESHOLD,
    max_missing_share: float = DEFAULT_MAX_MISSING_SHARE,
    causal: bool = False,
) -> FilledKeypoints:
    """The policy for a detector that places every joint of the person it finds (BlazePose does, hidden ones too).

    A low-confidence joint of a frame with a person keeps the detector's own estimate (it is usually near the
    truth: an arm behind the body; interpolating it from the nearest frame where it was seen could take it
    from seconds away, or from another person); only frames without a person (``present`` False) are filled,
    every joint interpolated over time as in :func:`fill_missing`. ``missing`` and ``valid`` follow the
    confidences as there: a frame without a person, or with more than ``max_missing_share`` of its joints
    below ``threshold``, is invalid. ``causal``: frames without a person hold the last frame with one
    (:func:`fill_missing`'s causal policy); before the first, their keypoints stay as given.
    """
    kp = np.asarray(kp, dtype=np.float64)
    present = np.asarray(present, dtype=bool)
    if present.shape != kp.shape[:1]:
        raise ValueError(f"fill_absent_frames: present must have shape {kp.shape[:1]}, found {present.shape}")
    if not np.isfinite(kp[present]).all():
        raise ValueError("fill_absent_frames: a frame with a person has non-finite keypoints")
    by_frame = fill_missing(kp, np.repeat(present[:, None], NUM_JOINTS, axis=1).astype(np.float64), threshold=0.5,
                            max_missing_share=1.0, causal=causal)
    confidences = fill_missing(kp, conf, threshold=threshold, max_missing_share=max_missing_share, causal=causal)
    valid = (confidences.missing.mean(axis=1) <= max_missing_share) & present
    return FilledKeypoints(xy=by_frame.xy, missing=confidences.missing, valid=valid)
