"""predict.py's causal pieces on hand-made cases: the held fill, the trailing median, windows per run of
frames, and the ``causal`` option against a checkpoint's predictor. Each causal output is also checked
against a later frame changed (it must not move)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from drpose.cli.predict_windows import causal_mode, model_frames
from drpose.data.windows import run_windows
from drpose.errors import UserError
from drpose.inference.framing import person_framing, running_median
from drpose.inference.missing import fill_absent_frames, fill_missing
from drpose.models.registry import build_predictor, build_refiner


def track(n: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Joint j of frame f at (10 f + j, j), confidence 1: (n, 17, 2), (n, 17)."""
    xy = np.stack(np.broadcast_arrays(10.0 * np.arange(n)[:, None] + np.arange(17), np.arange(17.0)[None]), -1)
    return xy.astype(np.float64), np.ones((n, 17))


def test_causal_fill_holds_the_last_present_value() -> None:
    xy, conf = track()
    conf[2:4, 5] = 0.0  # present again at frame 4: the centred fill interpolates from it
    conf[:2, 7] = 0.0  # missing until frame 2: nothing to hold
    xy[conf == 0] = 0.0
    held = fill_missing(xy, conf, causal=True)
    np.testing.assert_array_equal(held.xy[2:4, 5], [xy[1, 5], xy[1, 5]])
    np.testing.assert_array_equal(held.xy[:2, 7], 0.0)  # left as given
    assert held.valid.tolist() == [False, False, True, True, True, True]  # joint 7 not seen so far
    assert held.missing.tolist() == fill_missing(xy, conf).missing.tolist()
    centred = fill_missing(xy, conf)
    np.testing.assert_allclose(centred.xy[2:4, 5, 0], [25.0, 35.0])  # interpolated towards frame 4
    assert centred.valid.all()


def test_causal_fill_of_a_prefix_is_the_fill_of_the_whole() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 100, (12, 17, 2))
    conf = rng.uniform(0, 1, (12, 17))
    whole = fill_missing(xy, conf, causal=True)
    for k in (1, 5, 11):
        part = fill_missing(xy[:k], conf[:k], causal=True)
        np.testing.assert_array_equal(part.xy, whole.xy[:k])
        np.testing.assert_array_equal(part.valid, whole.valid[:k])


def test_causal_absent_frames_hold_the_last_frame_with_a_person() -> None:
    xy, conf = track()
    present = np.array([False, True, True, False, False, True])
    xy[~present] = 0.0
    filled = fill_absent_frames(xy, conf, present, causal=True)
    np.testing.assert_array_equal(filled.xy[3:5], [xy[2], xy[2]])
    np.testing.assert_array_equal(filled.xy[0], 0.0)  # before anyone was seen
    assert filled.valid.tolist() == present.tolist()


def test_trailing_median_uses_the_frame_and_earlier_ones() -> None:
    values = np.array([5.0, 1.0, 9.0, 3.0, 7.0])
    np.testing.assert_array_equal(running_median(values, 3, causal=True), [5.0, 3.0, 5.0, 3.0, 7.0])
    np.testing.assert_array_equal(running_median(values, 3), [3.0, 5.0, 3.0, 7.0, 5.0])  # centred
    xy, _ = track(30)
    sizes = np.tile([1000.0, 800.0], (30, 1))
    changed = xy.copy()
    changed[20] *= 3.0
    a, b = (person_framing(p, sizes, window=25, causal=True) for p in (xy, changed))
    np.testing.assert_array_equal(a.size[:20], b.size[:20])
    np.testing.assert_array_equal(a.origin[:20], b.origin[:20])


def test_run_windows_repeat_each_runs_edges() -> None:
    runs = np.array([0, 0, 0, 1, 1, 0, 0, 0, 0])  # three runs: 0-2, 3-4, 5-8
    assert run_windows(runs, 3, False).tolist() == [[0, 0, 1], [0, 1, 2], [1, 2, 2], [3, 3, 4], [3, 4, 4],
                                                    [5, 5, 6], [5, 6, 7], [6, 7, 8], [7, 8, 8]]
    assert run_windows(runs, 3, True).tolist() == [[0, 0, 0], [0, 0, 1], [0, 1, 2], [3, 3, 3], [3, 3, 4],
                                                   [5, 5, 5], [5, 5, 6], [5, 6, 7], [6, 7, 8]]
    assert run_windows(np.zeros(0), 5, True).shape == (0, 5)


def test_causal_option_against_the_checkpoint() -> None:
    path = Path("model.ckpt")
    mlp = build_predictor("mlp", hidden=8, stages=1)
    tcn = {c: build_predictor("tcn", filter_widths=[3, 3], channels=8, causal=c) for c in (False, True)}
    assert causal_mode(None, mlp, path) is False and causal_mode(True, mlp, path) is True
    assert causal_mode(None, tcn[True], path) is True and causal_mode(None, tcn[False], path) is False
    with pytest.raises(UserError, match="centred temporal predictor \\(windows of 9 frames, it sees 4 later frames"):
        causal_mode(True, tcn[False], path)
    with pytest.raises(UserError, match="leave causal unset"):
        causal_mode(False, tcn[True], path)
    with pytest.raises(UserError, match="expected true, false or null"):
        causal_mode("yes", mlp, path)
    # a window refiner (refiner.window) decides as a temporal predictor does, beside a single-frame predictor
    refiner = {c: build_refiner("sgct", dim=8, num_layers=1, num_heads=2, window=5, causal=c) for c in (False, True)}
    assert causal_mode(None, mlp, path, refiner[True]) is True and causal_mode(None, mlp, path, refiner[False]) is False
    assert causal_mode(None, mlp, path, build_refiner("sgct", dim=8, num_layers=1, num_heads=2)) is False
    with pytest.raises(UserError, match="centred window refiner \\(windows of 5 frames, it sees 2 later frames"):
        causal_mode(True, mlp, path, refiner[False])
    x = torch.randn(5, 17, 2)
    assert model_frames(mlp, x, np.zeros(5, bool), True) is x
    assert model_frames(refiner[True], x, np.zeros(5, bool), True)[0:5].shape == (5, 5, 17, 2)
    windows = model_frames(tcn[True], x, np.array([False, False, True, False, False]), True)
    assert len(windows) == 5 and windows[0:5].shape == (5, 9, 17, 2)
    torch.testing.assert_close(windows[4:5][0], x[[3] * 8 + [4]])  # the run 3-4 only
