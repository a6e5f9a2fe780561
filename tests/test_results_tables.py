"""drpose.results: the CMU tables built from the files scripts/reproduce_cmu.sh leaves in docs/results/."""

from __future__ import annotations

import json

import pytest

from drpose.results import ablation_rows, main


def _run(initial: float, refined: float | None) -> dict:
    res = {"initial/mpjpe": initial, "initial/p_mpjpe": initial - 40, "n_samples": 30,
           "initial/mpjpe_framewise": initial + 5, "initial/p_mpjpe_framewise": initial - 35}
    if refined is not None:
        res.update({"j_agg/mpjpe": refined, "j_agg/p_mpjpe": refined - 40, "j_agg/mpjpe_framewise": refined + 5,
                    "j_agg/p_mpjpe_framewise": refined - 35})
    return res


def _write(folder, name: str, res: dict) -> None:
    (folder / f"cmu_detector_{name}.json").write_text(json.dumps(res))


def test_table4_rows_from_the_four_runs(tmp_path, capsys):
    _write(tmp_path, "h1k1", _run(142.0, 130.0))
    _write(tmp_path, "table4_dcgct_sgct", _run(142.0, 133.5))
    _write(tmp_path, "table4_htnet_sgct_prm", _run(150.0, 137.25))
    _write(tmp_path, "table4_htnet_sgct", _run(150.0, 139.0))
    (tmp_path / "cmu_detector_h1k1_per_action.csv").write_text("action,n,initial/mpjpe,j_agg/mpjpe\nJump,30,142,130\n")
    rows = ablation_rows(tmp_path, "detector")
    assert [(r["predictor"], r["refiner"]) for r in rows] == [
        ("dcgct", "none"), ("dcgct", "sgct"), ("dcgct", "sgct_prm"),
        ("htnet", "none"), ("htnet", "sgct"), ("htnet", "sgct_prm")]
    assert main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| dcgct | none | 142.0 | 142.0 | 102.0 |" in out  # the predictor alone: initial = "refined"
    assert "| htnet | sgct_prm | 150.0 | 137.2 | 97.2 |" in out
    assert "| dcgct | sgct | 142.0 | 133.5 | 93.5 |" in out


def test_table4_refuses_runs_with_different_predictors(tmp_path):
    _write(tmp_path, "h1k1", _run(142.0, 130.0))
    _write(tmp_path, "table4_dcgct_sgct", _run(141.0, 133.5))
    with pytest.raises(ValueError, match="the dcgct runs of protocol detector have different initial predictors"):
        ablation_rows(tmp_path, "detector")


def test_no_ablation_table_without_its_runs(tmp_path, capsys):
    _write(tmp_path, "h1k1", _run(142.0, 130.0))
    (tmp_path / "cmu_detector_h1k1_per_action.csv").write_text("action,n,initial/mpjpe,j_agg/mpjpe\nJump,30,142,130\n")
    assert main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "Table 4" not in out and "| DRPose, refined | 130.0 (135.0) | 90.0 (95.0) |" in out
