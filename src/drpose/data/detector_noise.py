"""Detector-like 2D keypoint errors (the model of ``data/cmu/README.md``, "Detector-like errors").

Four effects, all magnitudes in :class:`DetectorNoiseConfig`:

1. per-joint Gaussian error, std ``sigma_px[j]`` per image axis (wrists and elbows largest, knees and
   ankles above hips and torso);
2. correlated from frame to frame: an AR(1) process ``e_t = rho e_(t-1) + sqrt(1 - rho^2) sigma z_t``
   started from its stationary law, so the marginal std stays ``sigma`` and the lag-1 autocorrelation
   is ``rho``;
3. gross outliers: each (camera, frame, joint) independently with probability ``p_outlier`` gets an
   extra isotropic Gaussian offset of std ``sigma_outlier_px`` per axis;
4. left/right swaps of one limb: at each (camera, frame) a swap starts with probability
   ``p_limb_swap_start``, exchanges the labels of one distal limb pair (the two knees and ankles, or the
   two elbows and wrists, chosen at random) and lasts a uniform number of frames in ``limb_swap_frames``.

Everything is drawn from one generator in a fixed order, so a seed gives the same errors every time.
:func:`one_frame_noise` draws the same law for single frames (the training augmentation's rows), vectorised
over rows that each have their own generator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from drpose.geometry.skeleton import NUM_JOINTS

# Distal limb pairs whose left/right labels a detector confuses: (right joints, left joints).
SWAP_LIMBS: tuple[tuple[tuple[int, ...], tuple[int, ...]], ...] = (
    ((2, 3), (5, 6)),  # RKnee, RFoot <-> LKnee, LFoot
    ((15, 16), (12, 13)),  # RElbow, RWrist <-> LElbow, LWrist
)


@dataclass(frozen=True)
class DetectorNoiseConfig:
    """Magnitudes of the detector-like errors, in pixels (defaults close to the CMU README's)."""

    # Hip RHip RKnee RFoot LHip LKnee LFoot Spine Thorax Neck Head LSho LElb LWri RSho RElb RWri
    sigma_px: tuple[float, ...] = (
        4.0, 4.5, 5.5, 6.0, 4.5, 5.5, 6.0, 4.0, 4.0, 4.5, 5.0, 4.5, 7.0, 8.0, 4.5, 7.0, 8.0,
    )
    frame_correlation: float = 0.8
    p_outlier: float = 0.01
    sigma_outlier_px: float = 30.0
    p_limb_swap_start: float = 0.004
    limb_swap_frames: tuple[int, int] = (3, 12)

    def __post_init__(self) -> None:
        if len(self.sigma_px) != NUM_JOINTS:
            raise ValueError(
                f"DetectorNoiseConfig.sigma_px: expected {NUM_JOINTS} values (one per joint), "
                f"found {len(self.sigma_px)}"
            )
        if any(s < 0 for s in self.sigma_px) or self.sigma_outlier_px < 0:
            raise ValueError("DetectorNoiseConfig: sigma_px and sigma_outlier_px must be >= 0")
        if not 0.0 <= self.frame_correlation < 1.0:
            raise ValueError(
                "DetectorNoiseConfig.frame_correlation: expected 0 <= rho < 1, "
                f"found {self.frame_correlation}"
            )
        for name in ("p_outlier", "p_limb_swap_start"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"DetectorNoiseConfig.{name}: expected a probability in [0, 1], found {p}")
        lo, hi = self.limb_swap_frames
        if not 1 <= lo <= hi:
            raise ValueError(
                f"DetectorNoiseConfig.limb_swap_frames: expected (min, max) with 1 <= min <= max, "
                f"found {self.limb_swap_frames}"
            )


def _ar1_noise(rng: np.random.Generator, shape: tuple[int, ...], rho: float) -> np.ndarray:
    """Unit-variance AR(1) sequences along axis 1 of ``shape`` (cams, N, ...), stationary from frame 0."""
    z = rng.standard_normal(shape)
    if shape[1] < 2 or rho == 0.0:
        return z
    first = z[:, :1]  # e_0 ~ N(0, 1): the stationary law
    # e_t = rho e_(t-1) + sqrt(1 - rho^2) z_t for t >= 1, as a linear filter along the frame axis.
    rest, _ = lfilter([np.sqrt(1.0 - rho**2)], [1.0, -rho], z[:, 1:], axis=1, zi=rho * first)
    return np.concatenate([first, rest], axis=1)


def _swap_mask(rng: np.random.Generator, cams: int, frames: int, cfg: DetectorNoiseConfig) -> np.ndarray:
    """(len(SWAP_LIMBS), cams, frames) bool: where each limb pair's labels are exchanged."""
    starts = rng.random((cams, frames)) < cfg.p_limb_swap_start
    cam_idx, frame_idx = np.nonzero(starts)
    limb = rng.integers(0, len(SWAP_LIMBS), size=len(cam_idx))
    lo, hi = cfg.limb_swap_frames
    length = rng.integers(lo, hi + 1, size=len(cam_idx))
    # +1 where a swap starts, -1 where it ends; a positive running sum marks swapped frames.
    edges = np.zeros((len(SWAP_LIMBS), cams, frames + 1), dtype=np.int64)
    np.add.at(edges, (limb, cam_idx, frame_idx), 1)
    np.add.at(edges, (limb, cam_idx, np.minimum(frame_idx + length, frames)), -1)
    return np.cumsum(edges, axis=-1)[..., :frames] > 0


def _exchange_limbs(poses: np.ndarray, swapped: np.ndarray) -> None:
    """Exchange, in place, the left/right labels of limb pair i of ``poses`` (..., 17, 2) where
    ``swapped[i]`` (a bool mask over the leading axes) is set."""
    for (right, left), mask in zip(SWAP_LIMBS, swapped):
        rows = poses[mask]  # (S, 17, 2), a copy
        rows[:, list(right) + list(left)] = rows[:, list(left) + list(right)]
        poses[mask] = rows


def apply_detector_noise(
    pose_2d_px: np.ndarray, cfg: DetectorNoiseConfig, seed: int | np.random.Generator
) -> np.ndarray:
    """Detector-like copy of exact 2D poses in pixels: (cams, N, 17, 2) or (N, 17, 2), same shape out.

    ``seed`` is an int or a ``np.random.Generator`` (advanced by the call); an int always gives the same
    errors.
    """
    arr = np.asarray(pose_2d_px)
    if arr.ndim not in (3, 4) or arr.shape[-2:] != (NUM_JOINTS, 2):
        raise ValueError(
            f"apply_detector_noise: expected 2D poses of shape (cams, N, {NUM_JOINTS}, 2) or "
            f"(N, {NUM_JOINTS}, 2), found {tuple(arr.shape)}"
        )
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    poses = arr[None] if arr.ndim == 3 else arr  # (C, N, 17, 2)
    cams, frames = poses.shape[:2]
    sigma = np.asarray(cfg.sigma_px, dtype=np.float64)[:, None]  # (17, 1)

    out = poses.astype(np.float64)  # a copy
    _exchange_limbs(out, _swap_mask(rng, cams, frames, cfg))

    out += sigma * _ar1_noise(rng, (cams, frames, NUM_JOINTS, 2), cfg.frame_correlation)  # (C, N, 17, 2)
    gross = rng.random((cams, frames, NUM_JOINTS)) < cfg.p_outlier
    offsets = rng.standard_normal((cams, frames, NUM_JOINTS, 2)) * cfg.sigma_outlier_px
    out += np.where(gross[..., None], offsets, 0.0)

    out = out.astype(arr.dtype if np.issubdtype(arr.dtype, np.floating) else np.float64)
    return out[0] if arr.ndim == 3 else out


def one_frame_noise(pose_2d_px: np.ndarray, cfg: DetectorNoiseConfig,
                    generators: Sequence[np.random.Generator]) -> np.ndarray:
    """Detector-like copies (k, 17, 2) of k exact single frames (k, 17, 2), pixels: each the law of one frame
    of :func:`apply_detector_noise`'s stationary sequence, row i drawing from ``generators[i]`` alone.

    One frame of the AR(1) process is N(0, sigma^2) whatever ``frame_correlation``; a limb swap covers the
    frame when one started d frames before it (d < the longest swap) and lasts more than d frames.
    """
    poses = np.asarray(pose_2d_px, dtype=np.float64)
    k, (lo, hi), limbs = len(poses), cfg.limb_swap_frames, len(SWAP_LIMBS)
    if poses.shape != (k, NUM_JOINTS, 2) or len(generators) != k:
        raise ValueError(f"one_frame_noise: expected ({len(generators)}, {NUM_JOINTS}, 2) poses, one per generator, "
                         f"found {tuple(poses.shape)}")
    if k == 0:
        return poses.copy()
    u = np.stack([g.random(3 * hi + NUM_JOINTS) for g in generators])  # (k, 3 hi + 17) uniforms
    z = np.stack([g.standard_normal((2, NUM_JOINTS, 2)) for g in generators])  # (k, 2, 17, 2) normals
    before = np.arange(hi)  # (hi,) frames between a swap's start and this frame
    starts = u[:, :hi] < cfg.p_limb_swap_start  # (k, hi)
    limb = (u[:, hi:2 * hi] * limbs).astype(np.int64)  # (k, hi) uniform over the limb pairs
    length = lo + (u[:, 2 * hi:3 * hi] * (hi - lo + 1)).astype(np.int64)  # (k, hi) uniform in [lo, hi]
    covers = starts & (length > before)  # (k, hi)

    out = poses.copy()
    _exchange_limbs(out, np.stack([(covers & (limb == i)).any(axis=1) for i in range(limbs)]))  # (limbs, k)
    sigma = np.asarray(cfg.sigma_px, dtype=np.float64)[:, None]  # (17, 1)
    out += sigma * z[:, 0]  # (k, 17, 2) the stationary per-joint error
    gross = u[:, 3 * hi:] < cfg.p_outlier  # (k, 17)
    return out + np.where(gross[..., None], z[:, 1] * cfg.sigma_outlier_px, 0.0)
