"""Detector-like 2D noise: determinism, measured spread, frame correlation, outlier and swap rates."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from drpose.data.detector_noise import SWAP_LIMBS, DetectorNoiseConfig, apply_detector_noise, one_frame_noise

CAMS, FRAMES = 4, 10_000


def _clean(cams: int = CAMS, frames: int = FRAMES) -> np.ndarray:
    # Distinct, recognisable joint positions: joint j sits at (100 j, 1000 + j) px in every frame.
    base = np.stack([100.0 * np.arange(17), 1000.0 + np.arange(17)], axis=-1)  # (17, 2)
    return np.broadcast_to(base, (cams, frames, 17, 2)).astype(np.float64)


def test_same_seed_same_errors_and_different_seeds_differ() -> None:
    cfg = DetectorNoiseConfig()
    x = _clean(2, 500)
    a = apply_detector_noise(x, cfg, 7)
    b = apply_detector_noise(x, cfg, 7)
    c = apply_detector_noise(x, cfg, 8)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).mean() > 1.0
    # A Generator seeded alike gives the same draws as the int seed.
    np.testing.assert_array_equal(a, apply_detector_noise(x, cfg, np.random.default_rng(7)))
    # The input is left untouched.
    np.testing.assert_array_equal(x, _clean(2, 500))


def test_single_camera_shape_kept() -> None:
    cfg = DetectorNoiseConfig()
    x = _clean(1, 300)
    single = apply_detector_noise(x[0], cfg, 3)
    assert single.shape == (300, 17, 2)
    np.testing.assert_array_equal(single, apply_detector_noise(x, cfg, 3)[0])


def test_per_joint_std_matches_config_without_outliers_and_swaps() -> None:
    sigma = tuple(float(s) for s in np.linspace(3.0, 9.0, 17))
    cfg = DetectorNoiseConfig(sigma_px=sigma, p_outlier=0.0, p_limb_swap_start=0.0)
    err = apply_detector_noise(_clean(), cfg, 0) - _clean()  # (C, N, 17, 2)
    measured = err.transpose(2, 0, 1, 3).reshape(17, -1).std(axis=1)
    # Effective sample size with rho = 0.8 is about 80,000 / 9: a 4% tolerance is > 3 standard errors.
    np.testing.assert_allclose(measured, sigma, rtol=0.04)
    assert abs(err.mean()) < 0.1


def test_lag1_autocorrelation_is_the_configured_one() -> None:
    for rho in (0.8, 0.3):
        cfg = DetectorNoiseConfig(frame_correlation=rho, p_outlier=0.0, p_limb_swap_start=0.0)
        err = apply_detector_noise(_clean(), cfg, 1) - _clean()
        e = err / np.asarray(cfg.sigma_px)[:, None]  # unit variance
        lag1 = (e[:, 1:] * e[:, :-1]).mean() / (e**2).mean()
        assert abs(lag1 - rho) < 0.01, (rho, lag1)
        # The marginal std does not grow along the sequence (stationary from the first frame).
        first = err[:, :1000].std() / err[:, -1000:].std()
        assert 0.9 < first < 1.1


def test_outlier_rate_and_size() -> None:
    cfg = DetectorNoiseConfig(
        sigma_px=(0.0,) * 17, p_outlier=0.01, sigma_outlier_px=30.0, p_limb_swap_start=0.0
    )
    err = apply_detector_noise(_clean(), cfg, 2) - _clean()
    hit = np.any(err != 0.0, axis=-1)  # (C, N, 17)
    n = hit.size  # 680,000 draws: binomial standard error 1.2e-4
    assert abs(hit.mean() - 0.01) < 6 * np.sqrt(0.01 * 0.99 / n)
    assert abs(err[hit].std() / 30.0 - 1.0) < 0.04  # ~13,600 values


def test_limb_swaps_exchange_whole_pairs_with_expected_rate() -> None:
    p = 0.004
    cfg = DetectorNoiseConfig(
        sigma_px=(0.0,) * 17, p_outlier=0.0, p_limb_swap_start=p, limb_swap_frames=(3, 12)
    )
    x = _clean(4, 20_000)
    out = apply_detector_noise(x, cfg, 5)
    for right, left in SWAP_LIMBS:
        swapped = np.all(out[..., list(right), :] == x[..., list(left), :], axis=(-1, -2))  # (C, N)
        # A swapped frame holds exactly the mirrored labels of the pair, both directions.
        np.testing.assert_array_equal(out[..., list(left), :][swapped], x[..., list(right), :][swapped])
        pair = list(right) + list(left)
        kept = np.all(out[..., pair, :] == x[..., pair, :], axis=(-1, -2))
        assert np.all(swapped ^ kept)
        # Each limb starts a swap with probability p / 2 per frame; a frame is swapped unless no swap that
        # started k frames before lasted longer than k: P(len > k) = 1 for k < 3, (12 - k) / 10 for 3..11.
        survive = np.array([1.0] * 3 + [(12 - k) / 10 for k in range(3, 12)])
        expected = 1.0 - np.prod(1.0 - p / 2 * survive)
        assert abs(swapped.mean() - expected) < 0.15 * expected, (swapped.mean(), expected)
    # Joints outside the two limb pairs are never moved.
    others = [j for j in range(17) if j not in sum((right + left for right, left in SWAP_LIMBS), ())]
    np.testing.assert_array_equal(out[..., others, :], x[..., others, :])


def test_mean_error_without_swaps_matches_rayleigh_means() -> None:
    # The norm of an isotropic 2D Gaussian of std s has mean s * sqrt(pi / 2); an outlier joint's error
    # has std sqrt(sigma^2 + sigma_outlier^2) per axis.
    cfg = DetectorNoiseConfig(p_limb_swap_start=0.0)
    err = apply_detector_noise(_clean(), cfg, 4) - _clean()
    sigma = np.asarray(cfg.sigma_px)
    gross = np.sqrt(sigma**2 + cfg.sigma_outlier_px**2)
    expected = np.sqrt(np.pi / 2) * ((1 - cfg.p_outlier) * sigma + cfg.p_outlier * gross)  # (17,)
    measured = np.linalg.norm(err, axis=-1).mean(axis=(0, 1))
    np.testing.assert_allclose(measured, expected, rtol=0.03)


def test_defaults_reproduce_the_cmu_detector_error_level() -> None:
    # The CMU benchmark's fixed detector 2D (README: mean error 7.7 px): the default model applied to
    # its exact 2D gives a mean error within 5% of the real file's, measured here on both.
    shared = os.environ.get("DRPOSE_SHARED", Path(__file__).resolve().parents[2] / ".." / "shared")
    cmu = Path(shared) / "data" / "cmu"
    if not (cmu / "data_2d_cmu_gt.npz").is_file():
        pytest.skip(f"CMU benchmark files not found under {cmu} (set DRPOSE_SHARED)")
    gt = np.load(cmu / "data_2d_cmu_gt.npz", allow_pickle=True)["positions_2d"].item()
    det = np.load(cmu / "data_2d_cmu_detector.npz", allow_pickle=True)["positions_2d"].item()
    real, ours = [], []
    for subject, clips in gt.items():
        for action, views in clips.items():
            exact = np.stack(views)  # (4, N, 17, 2)
            real.append(np.linalg.norm(np.stack(det[subject][action]) - exact, axis=-1).ravel())
            noisy = apply_detector_noise(exact, DetectorNoiseConfig(), 0)
            ours.append(np.linalg.norm(noisy - exact, axis=-1).ravel())
    real_mean, our_mean = np.concatenate(real).mean(), np.concatenate(ours).mean()
    assert abs(real_mean - 7.7) < 0.1
    assert abs(our_mean / real_mean - 1.0) < 0.05, (our_mean, real_mean)


def test_bad_inputs_have_clear_messages() -> None:
    with pytest.raises(ValueError, match=r"expected 2D poses of shape .* found \(10, 16, 2\)"):
        apply_detector_noise(np.zeros((10, 16, 2)), DetectorNoiseConfig(), 0)
    with pytest.raises(ValueError, match=r"sigma_px: expected 17 values .* found 3"):
        DetectorNoiseConfig(sigma_px=(1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match=r"frame_correlation: expected 0 <= rho < 1, found 1.0"):
        DetectorNoiseConfig(frame_correlation=1.0)
    with pytest.raises(ValueError, match=r"p_outlier: expected a probability"):
        DetectorNoiseConfig(p_outlier=1.5)
    with pytest.raises(ValueError, match=r"limb_swap_frames: .* found \(5, 2\)"):
        DetectorNoiseConfig(limb_swap_frames=(5, 2))


def _swap_probability(p_start: float, lo: int, hi: int) -> float:
    """P(one given limb pair is swapped at a frame of a stationary sequence), derived by hand: a swap that
    starts d frames before (probability p_start, this pair with 1/len(SWAP_LIMBS)) covers the frame when its
    length, uniform in [lo, hi], exceeds d."""
    n = hi - lo + 1
    longer = [sum(1 for length in range(lo, hi + 1) if length > d) / n for d in range(hi)]
    return 1.0 - float(np.prod([1.0 - p_start / len(SWAP_LIMBS) * q for q in longer]))


def _swapped(out: np.ndarray, clean: np.ndarray, limb: int) -> np.ndarray:
    # A swapped pair puts the left joint's exact position at the right label (errors are small by comparison).
    right, left = SWAP_LIMBS[limb]
    return np.abs(out[..., right[0], 0] - clean[..., left[0], 0]) < 40.0


def test_one_frame_noise_has_the_stationary_law_of_one_frame() -> None:
    cfg = DetectorNoiseConfig(p_limb_swap_start=0.05, p_outlier=0.0)
    k = 40_000
    clean = _clean(1, k)[0]  # (k, 17, 2)
    out = one_frame_noise(clean, cfg, [np.random.default_rng([9, i]) for i in range(k)])
    expected = _swap_probability(0.05, *cfg.limb_swap_frames)  # about 0.17
    for limb in range(len(SWAP_LIMBS)):
        rate = _swapped(out, clean, limb).mean()
        assert abs(rate - expected) < 4 * np.sqrt(expected * (1 - expected) / k), (limb, rate, expected)
    # The sequence model's last frame agrees with the same hand-derived rate.
    seq = apply_detector_noise(_clean(1, 13 * 3000).reshape(3000, 13, 17, 2), cfg, 2)[:, -1]  # (3000, 17, 2)
    seq_rate = _swapped(seq, clean[:3000], 0).mean()
    assert abs(seq_rate - expected) < 4 * np.sqrt(expected * (1 - expected) / 3000), (seq_rate, expected)
    # Unswapped joints: the per-joint sigma of every frame (the AR(1) process's stationary law).
    plain = one_frame_noise(clean, DetectorNoiseConfig(p_limb_swap_start=0.0, p_outlier=0.0),
                            [np.random.default_rng([9, i]) for i in range(k)]) - clean
    np.testing.assert_allclose(plain.std(axis=(0, 2)), DetectorNoiseConfig().sigma_px, rtol=0.03)


def test_one_frame_noise_outlier_rate_and_rows_independent_of_the_batch() -> None:
    cfg = DetectorNoiseConfig(p_limb_swap_start=0.0, p_outlier=0.1, sigma_outlier_px=200.0)
    k = 20_000
    clean = _clean(1, k)[0]
    err = one_frame_noise(clean, cfg, [np.random.default_rng([3, i]) for i in range(k)]) - clean
    gross = np.abs(err).max(axis=-1) > 60.0  # (k, 17): beyond 7 sigma of the plain error
    # P(|outlier offset| max axis > 60 px) for std 200 per axis is 1 - (P(|N(0,1)| < 0.3))^2 ~ 0.94.
    assert abs(gross.mean() - 0.1 * 0.94) < 0.006, gross.mean()
    # Row i depends on its own generator only: the same rows drawn in another batch come out alike.
    again = one_frame_noise(clean[5:8], cfg, [np.random.default_rng([3, i]) for i in range(5, 8)]) - clean[5:8]
    np.testing.assert_array_equal(again, err[5:8])
