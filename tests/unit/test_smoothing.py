"""The smoothed baseline: Savitzky-Golay and One-Euro against hand computations, sequences never mixed, the
causal One-Euro blind to the future, and the validation choice stored beside a checkpoint."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from drpose.errors import UserError
from drpose.inference.smoothing import (
    SMOOTHERS,
    apply_choice,
    choose_smoother,
    one_euro,
    savitzky_golay,
    smooth_sequences,
    smoothness_errors,
)


def signal(values) -> np.ndarray:
    """(F, 1, 1) poses of one scalar coordinate."""
    return np.asarray(values, dtype=np.float64)[:, None, None]


def test_savgol_order_one_window_three_is_a_moving_average_inside() -> None:
    out = savitzky_golay(signal([0, 3, 0, 3, 0]), fps=50, window=3, order=1)[:, 0, 0]
    assert out[1:4].tolist() == pytest.approx([1.0, 2.0, 1.0])  # (0+3+0)/3, (3+0+3)/3, ...


def test_savgol_keeps_polynomials_of_its_order() -> None:
    t = np.arange(20.0)
    quad = signal(0.5 * t**2 - 3 * t + 2)
    np.testing.assert_allclose(savitzky_golay(quad, fps=50, window=7, order=2), quad, atol=1e-9)
    short = signal([1.0, 5.0])  # shorter than order + 1: returned as it is
    np.testing.assert_array_equal(savitzky_golay(short, fps=50, window=9, order=2), short)
    with pytest.raises(UserError, match="centred"):
        savitzky_golay(quad, fps=50, causal=True)


def test_one_euro_with_beta_zero_is_exponential_smoothing_by_hand() -> None:
    fps, fc = 50.0, 1.0
    a = 1.0 / (1.0 + (1.0 / (2 * math.pi * fc)) / (1.0 / fps))  # alpha = 1 / (1 + tau / dt) = 0.1116
    out = one_euro(signal([0, 1, 1]), fps, causal=True, min_cutoff=fc, beta=0.0)[:, 0, 0]
    assert out.tolist() == pytest.approx([0.0, a, a + a * (1 - a)])


def test_one_euro_beta_follows_fast_motion_closer() -> None:
    ramp = signal(np.arange(30.0) * 0.05)  # 2.5 units/s
    slow = one_euro(ramp, 50, causal=True, min_cutoff=1.0, beta=0.0)
    fast = one_euro(ramp, 50, causal=True, min_cutoff=1.0, beta=5.0)
    assert abs(fast[-1] - ramp[-1]).item() < abs(slow[-1] - ramp[-1]).item()  # less lag with speed


def test_causal_one_euro_never_sees_the_future() -> None:
    x = np.random.default_rng(0).normal(size=(40, 17, 3))
    y = x.copy()
    y[25:] += 10.0  # change every frame from 25 on
    a = one_euro(x, 50, causal=True, min_cutoff=2.0, beta=1.0)
    b = one_euro(y, 50, causal=True, min_cutoff=2.0, beta=1.0)
    np.testing.assert_array_equal(a[:25], b[:25])
    offline = one_euro(y, 50, causal=False, min_cutoff=2.0, beta=1.0)
    assert not np.allclose(offline[:25], a[:25])  # the zero-phase pass does use later frames


@pytest.mark.parametrize("method", sorted(SMOOTHERS))
def test_sequences_are_never_mixed_and_row_order_is_kept(method) -> None:
    still = np.zeros((10, 17, 3))
    far = np.full((10, 17, 3), 100.0)
    poses = np.concatenate([still, far])  # (20, 17, 3): two sequences of constant poses
    sequence = np.repeat([0, 1], 10)
    frame = np.tile(np.arange(10), 2)
    perm = np.random.default_rng(1).permutation(20)
    params = {"window": 5, "order": 2} if method == "savgol" else {"min_cutoff": 1.0}
    out = smooth_sequences(poses[perm], sequence[perm], frame[perm], method, 50.0, **params)
    np.testing.assert_allclose(out, poses[perm], atol=1e-9)  # a constant stays constant: nothing blended


def test_smoothness_errors_by_hand() -> None:
    pred = signal([0, 1, 3, 6]).repeat(3, axis=2)  # x = y = z
    out = smoothness_errors(pred, np.zeros_like(pred), np.zeros(4, int), np.arange(4))
    r3 = math.sqrt(3)
    assert out["mpjpe"] == pytest.approx(r3 * (0 + 1 + 3 + 6) / 4)
    assert out["mpjve"] == pytest.approx(r3 * 2.0) and out["accel_error"] == pytest.approx(r3 * 1.0)


def noisy_clips(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(120) / 50.0
    truth = np.stack([np.sin(2 * np.pi * 0.5 * t + k) for k in range(17 * 3)], -1).reshape(-1, 17, 3) * 100
    truth = np.concatenate([truth, -truth])  # two sequences, mm
    pred = truth + rng.normal(0, 10.0, truth.shape)
    return pred, truth, np.repeat([0, 1], 120), np.tile(np.arange(120), 2)


def test_choice_lowers_the_validation_error_and_is_json(tmp_path) -> None:
    pred, truth, sequence, frame = noisy_clips(0)
    choice = choose_smoother(pred, truth, sequence, frame, fps=50.0)
    assert choice["value"] == min(r["mpjpe"] for r in choice["tried"])
    assert choice["value"] < choice["unsmoothed"]["mpjpe"]
    json.dumps(choice)  # JSON-able as it is
    causal = choose_smoother(pred, truth, sequence, frame, fps=50.0, causal=True, criterion="accel_error")
    assert causal["method"] == "one_euro" and causal["causal"] is True
    assert {r["method"] for r in causal["tried"]} == {"one_euro"}
    # stored beside the checkpoint, tied to its weights, and applied to other (test) predictions
    from drpose.checkpoints.smooth_sidecar import read_smooth_choice, store_smooth_choice

    weights = {"w": torch.ones(3)}
    store_smooth_choice(tmp_path / "refiner.ckpt", weights, {**choice, "split": "val"})
    stored = read_smooth_choice(tmp_path / "refiner.ckpt", weights)
    other, other_truth, seq2, fr2 = noisy_clips(1)
    smoothed = apply_choice(other, seq2, fr2, stored)
    before = smoothness_errors(other, other_truth, seq2, fr2)["mpjpe"]
    assert smoothness_errors(smoothed, other_truth, seq2, fr2)["mpjpe"] < before
    with pytest.raises(UserError, match="another version"):
        read_smooth_choice(tmp_path / "refiner.ckpt", {"w": torch.zeros(3)})
    with pytest.raises(ValueError, match="validation split only"):
        store_smooth_choice(tmp_path / "refiner.ckpt", weights, {**choice, "split": "test"})
    with pytest.raises(UserError, match="criterion must be one of"):
        choose_smoother(pred, truth, sequence, frame, fps=50.0, criterion="p_mpjpe")


def test_a_choice_at_another_frame_rate_keeps_its_time_scale():
    from drpose.inference.smoothing import at_rate, smooth_runs

    savgol = {"method": "savgol", "params": {"window": 21, "order": 2}, "fps": 50.0, "causal": False}
    assert at_rate(savgol, 10.0)["params"] == {"window": 5, "order": 2}  # 21 frames at 50/s = 0.42 s ~ 5 at 10/s
    assert at_rate({**savgol, "params": {"window": 5, "order": 3}}, 10.0)["params"]["window"] == 5  # > order
    euro = {"method": "one_euro", "params": {"min_cutoff": 1.0, "beta": 0.5}, "fps": 50.0, "causal": True}
    assert at_rate(euro, 10.0) == {**euro, "fps": 10.0}  # cutoffs in Hz carry over
    # An invalid frame breaks the sequence: a constant-velocity run is kept by a Savitzky-Golay of order 2
    # on each side, and the invalid frame itself is left as it is.
    poses = np.arange(20, dtype=np.float64)[:, None, None] * np.ones((1, 17, 3))
    poses[10] = 999.0
    valid = np.ones(20, dtype=bool)
    valid[10] = False
    out = smooth_runs(poses, valid, {**savgol, "params": {"window": 5, "order": 2}})
    np.testing.assert_allclose(out, poses, atol=1e-9)
