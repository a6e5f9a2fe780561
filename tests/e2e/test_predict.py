"""predict.py on keypoint files: one output entry per input frame, flagged frames kept, batching invisible."""

from __future__ import annotations

import math

import numpy as np

from conftest import compose


def keypoint_file(tmp_path, n=7):
    """H36M-17 pixels of a stick figure drifting right; frame 3 has no person (all joints confidence 0)."""
    rng = np.random.default_rng(0)
    base = np.stack([rng.uniform(200, 440, 17), rng.uniform(100, 400, 17)], axis=-1)  # (17, 2)
    xy = base[None] + np.arange(n)[:, None, None] * [3.0, 0.0]  # (N, 17, 2)
    conf = np.full((n, 17), 0.9)
    conf[3] = 0.0
    xy[3] = np.nan  # allowed: every joint of the frame is marked missing
    path = tmp_path / "kp.npz"
    np.savez(path, keypoints=np.concatenate([xy, conf[..., None]], -1), layout="h36m17", width=640, height=480)
    return path, xy, conf


def run_predict(tmp_path, ckpt, *extra):
    from drpose.cli.predict import predict

    tmp_path.mkdir(parents=True, exist_ok=True)
    path, xy, conf = keypoint_file(tmp_path)
    cfg = compose("predict", tmp_path, [f"input={path}", f"ckpt_path={ckpt}", "sampler.H=2", "sampler.K=2",
                                        "progress=false", *extra])
    return predict(cfg), xy, conf


def test_one_entry_per_frame_and_the_2d_input_kept(tmp_path, tiny_refiner_ckpt):
    (out, seconds), xy, conf = run_predict(tmp_path, tiny_refiner_ckpt)
    n = len(xy)
    assert out["pose_3d"].shape == (n, 17, 3) and out["hypotheses"].shape == (n, 2, 17, 3)
    assert out["valid"].tolist() == [True, True, True, False, True, True, True]  # the empty frame: kept, flagged
    assert out["missing"][3].all() and not out["missing"][[0, 1, 2, 4, 5, 6]].any()
    keep = [0, 1, 2, 4, 5, 6]
    np.testing.assert_allclose(out["keypoints_2d"][keep], xy[keep], atol=1e-3)  # H36M input: unchanged pixels
    assert (out["keypoints_2d"][3] == 0).all() and (out["scores"][3] == 0).all()
    np.testing.assert_allclose(out["scores"][keep], 0.9, atol=1e-6)
    assert out["image_size"].tolist() == [[640, 480]] * n and math.isnan(float(out["fps"]))
    assert np.isfinite(out["pose_3d"]).all() and "detected" not in out
    assert seconds["lifter"] > 0 and seconds["refiner"] > 0 and math.isnan(seconds["detector"])


def test_batching_does_not_change_the_prediction(tmp_path, tiny_refiner_ckpt):
    (whole, _), _, _ = run_predict(tmp_path / "a", tiny_refiner_ckpt, "batch_size=256")
    (pieces, _), _, _ = run_predict(tmp_path / "b", tiny_refiner_ckpt, "batch_size=2")
    for key in ("pose_3d", "initial", "hypotheses", "root"):  # the sampler's noise is keyed by the frame index
        np.testing.assert_allclose(pieces[key], whole[key], atol=1e-3, err_msg=key)


def test_uncertainty_applies_the_stored_scale_and_radius_map(tmp_path, tiny_refiner_ckpt):
    """A hand-made K=2 calibration (scale 2, knots 0..4 evenly at levels 0..1): uncertainty = 2 x the
    hypotheses' per-coordinate std, computed here from the written hypotheses; radius90 = 3.6 x that."""
    from drpose.checkpoints.calibration import store_calibration
    from drpose.checkpoints.files import load_checkpoint

    entry = {"kind": "hand", "scale": [2.0] * 16, "radius_map": np.linspace(0, 4, 201).tolist(), "H": 2, "K": 2,
             "method": "ddim", "eta": 1.0, "split": "val", "n_poses": 1, "folds": 2, "heldout": {}}
    ckpt = tmp_path / "calibrated.ckpt"
    store_calibration(load_checkpoint(tiny_refiner_ckpt), ckpt, {"K2": entry})
    (out, _), _, _ = run_predict(tmp_path / "run", ckpt)
    hyps = out["hypotheses"].astype(np.float64)  # (N, 2, 17, 3) mm
    std = np.sqrt(((hyps - hyps.mean(1, keepdims=True)) ** 2).sum(axis=(1, 3)) / 3)  # H - 1 = 1
    want = 2.0 * std
    want[:, 0] = 0.0  # the root has no uncertainty
    np.testing.assert_allclose(out["uncertainty"], want, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(out["uncertainty_radius90"], 3.6 * want, rtol=1e-4, atol=1e-3)
