"""Calibrated uncertainty end to end: train.py stores a validation calibration in refiner.ckpt, eval.py
applies it (or says it has none for this K), eval.split=val eval.calibrate=fit adds one, never on test."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import TINY, compose

KEYS = ("spearman_joint", "spearman_pose", "ece_raw", "ece", "ause")


def _eval(tmp_path: Path, ckpt: str, *extra: str) -> dict:
    from drpose.cli.eval import evaluate

    cfg = compose("eval", tmp_path, [f"ckpt_path={ckpt}", "sampler.H=2", "logger=none",
                                     "trainer.enable_progress_bar=false", "eval.figures=0", *extra])
    return evaluate(cfg)


@pytest.mark.slow
def test_train_stores_calibration_and_eval_applies_it(tmp_path):
    from drpose.cli.train import train

    cfg = compose("train", tmp_path / "t", [*TINY, "refiner.num_layers=2", "predictor.depth=1"])
    res = train(cfg)
    ckpt = Path(res["checkpoint"])
    stored = torch.load(ckpt, weights_only=True)["calibration"]  # plain types only
    assert set(stored) == {"K2"} and stored["K2"]["split"] == "val" and len(stored["K2"]["scale"]) == 16
    assert stored["K2"]["n_poses"] > 0 and stored["K2"]["kind"] in stored["K2"]["heldout"]
    for key in KEYS:
        assert f"uncertainty/{key}" in res, key
    assert 0 <= res["uncertainty/ece"] <= 1 and -1 <= res["uncertainty/spearman_joint"] <= 1
    assert res["uncertainty/calibration"].startswith(stored["K2"]["kind"])
    assert np.allclose(res["uncertainty/scale"], stored["K2"]["scale"])
    run = Path(cfg.paths.output_dir)
    assert (run / "figures" / "reliability.png").stat().st_size > 0
    assert (run / "figures" / "sparsification.png").stat().st_size > 0
    arrays = np.load(run / "uncertainty.npz")
    n = res["n_samples"]
    assert arrays["sigma"].shape == arrays["error"].shape == (n, 16)
    # The default spread: the hypotheses' and the flip passes' variances add (docs/uncertainty.md).
    assert stored["K2"]["spread"] == res["uncertainty/spread"] == str(arrays["spread"]) == "hypotheses+flip"
    np.testing.assert_allclose(arrays["sigma"] ** 2, arrays["sigma_hypotheses"] ** 2 + arrays["sigma_flip"] ** 2)
    assert (arrays["sigma_flip"] > 0).all() and (arrays["sigma"] > arrays["sigma_hypotheses"]).all()
    # The stored numbers recomputed by hand from the saved arrays (scipy's Spearman, the chi-3 CDF or
    # numpy's linear interpolation of the stored radius map).
    from scipy import stats

    cal = arrays["sigma"] * arrays["scale"]
    assert res["uncertainty/spearman_joint"] == pytest.approx(
        stats.spearmanr(cal.ravel(), arrays["error"].ravel()).statistic, abs=1e-9)
    knots = res["uncertainty/radius_map"]
    assert knots == stored["K2"].get("radius_map")
    r = arrays["error"] / cal
    u = stats.chi(3).cdf(r) if knots is None else np.interp(r, knots, np.linspace(0, 1, len(knots)))
    ece = np.mean([abs((u <= p).mean() - p) for p in np.arange(1, 100) / 100])
    assert res["uncertainty/ece"] == pytest.approx(ece, abs=1e-9)

    # Another K: the checkpoint has no calibration for it, so scale 1 and ece == ece_raw.
    k1 = _eval(tmp_path / "e1", str(ckpt), "sampler.K=1")
    assert k1["uncertainty/calibration"].startswith("none") and k1["uncertainty/ece"] == k1["uncertainty/ece_raw"]
    # Fit K=1 on the validation split: a new checkpoint holding both entries, whose eval applies K1.
    # (of the hypotheses alone: a stored calibration applies its own spread whatever eval.spread says).
    fit = _eval(tmp_path / "f1", str(ckpt), "sampler.K=1", "eval.split=val", "eval.calibrate=fit",
                "eval.spread=hypotheses")
    new = Path(fit["uncertainty/calibrated_checkpoint"])
    assert set(torch.load(new, weights_only=True)["calibration"]) == {"K1", "K2"}
    again = _eval(tmp_path / "e2", str(new), "sampler.K=1")
    assert again["uncertainty/calibration"].startswith(fit["uncertainty/fit"]["kind"])
    assert fit["uncertainty/fit"]["spread"] == again["uncertainty/spread"] == "hypotheses"
    raw = again["uncertainty/spearman_joint_raw"]
    assert raw == pytest.approx(again["uncertainty/baseline/hypotheses/spearman_joint"])
    assert again["j_agg/mpjpe"] == pytest.approx(k1["j_agg/mpjpe"], abs=1e-9)
    # Never on the test split; H = 1 has no spread, so no uncertainty keys.
    with pytest.raises(ValueError, match="validation split only"):
        _eval(tmp_path / "f2", str(ckpt), "eval.calibrate=fit")
    h1 = _eval(tmp_path / "e3", str(ckpt), "sampler.H=1")
    assert not any(k.startswith("uncertainty/") for k in h1)
    json.dumps(res)  # results.json stays plain JSON
