"""Uncertainty metrics and calibration against answers known without the code: Gaussian samples of a known
sigma, perfectly ranked cases, scipy's independent implementations, hand-computed sparsification."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import stats

from drpose.metrics.calibration import (
    choose_calibration,
    fit,
    fit_global_ece,
    fit_global_ml,
    fit_per_joint_ml,
    heldout_scores,
)
from drpose.metrics.uncertainty import (
    ause,
    chi3_cdf,
    error_radius,
    expected_calibration_error,
    flip_sigma,
    hypothesis_sigma,
    pit,
    radius_map_cdf,
    rankdata,
    sparsification,
    spearman,
    spread_sigma,
    summarize,
)


def gaussian_joints(n: int, j: int, seed: int = 0, sigma_range=(5.0, 40.0)):
    """sigma (n, j) in mm and errors of 3D isotropic Gaussian draws with that sigma."""
    g = torch.Generator().manual_seed(seed)
    lo, hi = sigma_range
    sigma = lo + (hi - lo) * torch.rand(n, j, generator=g, dtype=torch.float64)
    error = (torch.randn(n, j, 3, generator=g, dtype=torch.float64) * sigma[..., None]).norm(dim=-1)
    return sigma, error


def test_chi3_cdf_matches_scipy():
    r = torch.linspace(0, 6, 61, dtype=torch.float64)
    assert np.allclose(chi3_cdf(r).numpy(), stats.chi(3).cdf(r.numpy()), atol=1e-12)


def test_rankdata_and_spearman_match_scipy_with_ties():
    x = torch.tensor([3.0, 1, 2, 2, 5, 1, 7, 2])
    assert np.array_equal(rankdata(x).numpy(), stats.rankdata(x.numpy()))
    g = torch.Generator().manual_seed(1)
    a = torch.randn(400, generator=g).round(decimals=1)  # many ties
    b = a + torch.randn(400, generator=g)
    assert float(spearman(a, b)) == pytest.approx(stats.spearmanr(a.numpy(), b.numpy()).statistic, abs=1e-12)


def test_perfect_ranking_gives_spearman_one():
    x = torch.rand(100, 16, dtype=torch.float64)
    assert float(spearman(x, torch.exp(3 * x))) == pytest.approx(1.0, abs=1e-12)  # any increasing map
    assert float(spearman(x, -x)) == pytest.approx(-1.0, abs=1e-12)
    with pytest.raises(ValueError, match="constant"):
        spearman(torch.ones(10), torch.rand(10))


def test_gaussian_with_known_sigma_is_calibrated():
    sigma, error = gaussian_joints(20000, 4)
    res = summarize(sigma, error)
    # PIT of the true law is uniform: the ECE is sampling noise only (about 0.4 / sqrt(n) on average).
    assert res["ece_raw"] < 0.006
    assert res["ece"] == res["ece_raw"]
    # Spearman equals scipy's on the same values, and the population value is clearly positive.
    want = stats.spearmanr(sigma.flatten().numpy(), error.flatten().numpy()).statistic
    assert res["spearman_joint"] == pytest.approx(want, abs=1e-12)
    assert 0.4 < want < 0.8


def test_sigma_from_hypotheses_is_unbiased_and_calibrated():
    # H = 10 hypotheses drawn around the reported pose with sigma 20 mm; the truth is another draw.
    g = torch.Generator().manual_seed(2)
    n, h, j, sig = 3000, 10, 16, 20.0
    pose = torch.randn(n, 1, j, 3, generator=g, dtype=torch.float64) * 100
    hyps = pose + torch.randn(n, h, j, 3, generator=g, dtype=torch.float64) * sig
    truth = pose[:, 0] + torch.randn(n, j, 3, generator=g, dtype=torch.float64) * sig
    s = hypothesis_sigma(hyps)  # (n, j)
    assert float(s.pow(2).mean()) == pytest.approx(sig**2, rel=0.01)  # unbiased variance
    error = (pose[:, 0] - truth).norm(dim=-1)
    # Sigma estimated from 27 squared deviations: a small finite-H miscalibration only.
    assert float(expected_calibration_error(pit(error, s))) < 0.02
    with pytest.raises(ValueError, match="H >= 2"):
        hypothesis_sigma(hyps[:, :1])


def test_flip_term_is_the_variance_of_the_two_passes_and_adds_to_the_hypotheses():
    """sigma_flip is the hypothesis_sigma of the two flip passes themselves (a two-member ensemble), and the
    hypotheses+flip spread is the total variance when every hypothesis is shifted by +-gap/2 (the 2H rows'
    variance around their mean, by the law of total variance, with the between part's H - 1 degrees of freedom)."""
    g = torch.Generator().manual_seed(5)
    n, h, j = 50, 10, 17
    initial = torch.randn(n, j, 3, generator=g, dtype=torch.float64)
    gap = torch.randn(n, j, 3, generator=g, dtype=torch.float64)  # f(x) - flip f(flip x)
    passes = torch.stack([initial + gap / 2, initial - gap / 2], dim=1)  # (n, 2, j, 3)
    torch.testing.assert_close(flip_sigma(gap), hypothesis_sigma(passes))
    torch.testing.assert_close(flip_sigma(torch.tensor([[[3.0, 0.0, 4.0]]])), torch.tensor([[5 / math.sqrt(6)]]))
    hyps = initial[:, None] + torch.randn(n, h, j, 3, generator=g, dtype=torch.float64)
    total = spread_sigma(hypothesis_sigma(hyps), flip_sigma(gap), "hypotheses+flip")
    rows = torch.cat([hyps + gap[:, None] / 2, hyps - gap[:, None] / 2], dim=1)  # (n, 2h, j, 3)
    ss = (rows - rows.mean(1, keepdim=True)).pow(2).sum(dim=(1, 3))  # 2 SS_between + SS_within
    ss_within = 2 * h * gap.pow(2).sum(-1) / 4
    want = (((ss - ss_within) / 2) / (3 * (h - 1)) + ss_within / (3 * h)).sqrt()  # per-part unbiased variances
    torch.testing.assert_close(total, want)
    torch.testing.assert_close(spread_sigma(hypothesis_sigma(hyps), flip_sigma(gap), "hypotheses"),
                               hypothesis_sigma(hyps))
    with pytest.raises(ValueError, match="unknown uncertainty spread"):
        spread_sigma(total, total, "flip_only")


def test_overconfident_spread_is_miscalibrated_and_calibration_fixes_it():
    sigma, error = gaussian_joints(6000, 16, seed=3)
    shrunk = sigma / 5  # reports 5x too little spread
    fitted = fit_global_ml(shrunk, error)
    assert torch.allclose(fitted, torch.full((16,), 5.0, dtype=torch.float64), rtol=0.02)
    res = summarize(shrunk, error, fitted)
    # Nearly every error lies outside every ball: observed share ~0 at all levels -> ECE ~ mean(p) = 0.5.
    assert res["ece_raw"] > 0.45
    assert res["ece"] < 0.01
    assert res["spearman_joint"] == pytest.approx(res["spearman_joint_raw"], abs=1e-12)  # one scale keeps ranks


def test_per_joint_calibration_chosen_only_when_joints_differ():
    sigma, error = gaussian_joints(4000, 4, seed=4)
    factors = torch.tensor([1.0, 2.0, 4.0, 8.0], dtype=torch.float64)
    per_joint = sigma / factors  # each joint over-confident by a different factor
    np.testing.assert_allclose(fit_per_joint_ml(per_joint, error).numpy(), factors.numpy(), rtol=0.03)
    chosen = choose_calibration(per_joint, error)
    assert chosen["kind"].startswith("per_joint")
    np.testing.assert_allclose(chosen["scale"], factors.numpy(), rtol=0.05)
    scores = heldout_scores(per_joint, error)
    assert scores["per_joint_ml"]["ece"] < 0.02 < scores["global_ml"]["ece"]
    assert scores["per_joint_ml"]["nll"] < scores["global_ml"]["nll"]


def test_sparsification_by_hand():
    error = torch.tensor([4.0, 1.0, 3.0, 2.0])
    # Uncertainty in the error's order: the curve is the oracle.
    sp = sparsification(error, error, steps=4)
    np.testing.assert_allclose(sp["fraction"].numpy(), [0, 0.25, 0.5, 0.75])
    np.testing.assert_allclose(sp["oracle"].numpy(), [2.5, 2.0, 1.5, 1.0])
    np.testing.assert_allclose(sp["curve"].numpy(), sp["oracle"].numpy())
    assert float(ause(error, error, steps=4)) == 0.0
    # Reversed order: discards 1, then 2, then 3: means 3, 3.5, 4.
    sp = sparsification(error, -error, steps=4)
    np.testing.assert_allclose(sp["curve"].numpy(), [2.5, 3.0, 3.5, 4.0])
    assert float(ause(error, -error, steps=4)) == pytest.approx((0 + 1 + 2 + 3) / 4)
    # A constant uncertainty discards at the mean error: the curve stays flat at the mean.
    sp = sparsification(error, torch.zeros(4), steps=4)
    np.testing.assert_allclose(sp["curve"].numpy(), [2.5] * 4)
    # Ties in part: uncertainties (1, 1, 0, 0): the first discard takes the mean of errors 4 and 1.
    sp = sparsification(error, torch.tensor([1.0, 1.0, 0.0, 0.0]), steps=4)
    np.testing.assert_allclose(sp["curve"].numpy(), [2.5, (10 - 2.5) / 3, 2.5, 2.5])


def test_summarize_baselines_and_pose_spearman():
    sigma, error = gaussian_joints(500, 16, seed=5)
    res = summarize(sigma, error, baselines={"oracle_error": error, "constant_per_joint": torch.arange(16.0)})
    assert res["baseline/oracle_error/spearman_joint"] == pytest.approx(1.0)
    assert res["baseline/oracle_error/ause"] == pytest.approx(0.0, abs=1e-9)
    pose_want = stats.spearmanr(sigma.mean(1).numpy(), error.mean(1).numpy()).statistic
    assert res["spearman_pose"] == pytest.approx(pose_want, abs=1e-12)
    assert math.isfinite(res["baseline/constant_per_joint/spearman_joint"])
    with pytest.raises(ValueError, match="scale"):
        summarize(sigma, error, torch.ones(3))


def test_calibration_entry_records_the_sampler_method_and_warns_on_a_mismatch(caplog):
    import logging

    from drpose.checkpoints.calibration import stored_calibration
    from drpose.checkpoints.stored import upgrade_calibration
    from drpose.evaluation.uncertainty import fit_entry

    g = torch.Generator().manual_seed(3)
    sigma = torch.rand(40, 16, generator=g, dtype=torch.float64) + 0.5
    arrays = {"sigma_hypotheses": sigma, "sigma_flip": torch.zeros_like(sigma), "error": 2.0 * sigma}
    entry = fit_entry(arrays, {"H": 10, "K": 1, "method": "ddim", "eta": 1.0}, "val", "hypotheses+flip")
    assert entry["method"] == "ddim" and entry["spread"] == "hypotheses+flip" and "sampler" not in entry
    old_entry = {k: v for k, v in entry.items() if k != "spread"}  # stored before the spread was recorded
    assert stored_calibration(upgrade_calibration({"K1": old_entry}), {"K": 1})[2] == "hypotheses"
    with caplog.at_level(logging.WARNING, logger="drpose"):
        stored_calibration({"K1": entry}, {"H": 10, "K": 1, "method": "ddim", "eta": 1.0})
        assert not caplog.records
        stored_calibration({"K1": entry}, {"H": 10, "K": 1, "method": "other", "eta": 1.0})
        assert "method=ddim" in caplog.text
        caplog.clear()
        old = {k: v for k, v in entry.items() if k != "method"}  # written before the rename: nothing to compare
        stored_calibration({"K1": old}, {"H": 10, "K": 1, "method": "ddim", "eta": 1.0})
        assert not caplog.records


def test_radius_map_cdf_and_radius_by_hand():
    knots = torch.tensor([0.0, 1.0, 3.0, 3.0, 4.0], dtype=torch.float64)  # levels 0, 1/4, 1/2, 3/4, 1
    r = torch.tensor([0.0, 0.5, 1.0, 2.0, 2.9999, 3.0, 3.5, 4.0, 9.0], dtype=torch.float64)
    # Linear between knots; at the repeated knot 3 the CDF jumps from 1/2 to 3/4; 1 from the last knot on.
    np.testing.assert_allclose(radius_map_cdf(r, knots).numpy(),
                               [0, 0.125, 0.25, 0.375, 0.5, 0.75, 0.875, 1, 1], atol=1e-4)
    sigma = torch.tensor([10.0, 20.0], dtype=torch.float64)
    np.testing.assert_allclose(error_radius(sigma, 0.375, knots).numpy(), [20.0, 40.0])
    np.testing.assert_allclose(error_radius(sigma, 0.9).numpy(), sigma.numpy() * stats.chi(3).ppf(0.9), rtol=1e-9)
    for bad in ([1.0, 2.0], [0.0, 2.0, 1.0], [0.0, float("nan")]):
        with pytest.raises(ValueError, match="radius map"):
            radius_map_cdf(r, torch.tensor(bad))


def test_radius_map_calibrates_a_spread_no_gaussian_scale_can():
    """A spread that misjudges each joint by a random factor (log-normal, sd 0.8): err / sigma is far wider
    than chi-3, so even the best scale leaves a large ECE; the map fitted on one half calibrates the other."""
    sigma, error = gaussian_joints(8000, 16, seed=7)
    g = torch.Generator().manual_seed(8)
    reported = sigma * torch.exp(0.8 * torch.randn(sigma.shape, generator=g, dtype=torch.float64))
    fit_rows, new_rows = slice(0, 4000), slice(4000, None)
    best = fit_global_ece(reported[new_rows], error[new_rows])  # the best scale, even fitted on the new rows
    assert float(expected_calibration_error(pit(error[new_rows], reported[new_rows] * best))) > 0.05
    scale, radius_map = fit("global_ml+map", reported[fit_rows], error[fit_rows])
    res = summarize(reported[new_rows], error[new_rows], scale, radius_map=radius_map)
    assert res["ece"] < 0.01  # sampling noise of 64,000 joints and of the 200 knots
    chosen = choose_calibration(reported, error)
    assert chosen["kind"].endswith("+map") and len(chosen["radius_map"]) == 201
