"""drpose.reporting.cmu_tables: the CMU tables built from the files one scripts/reproduce_cmu.sh invocation wrote."""

from __future__ import annotations

import json

import pytest

from drpose.reporting.cmu_tables import Files, ablation_rows, main, mean_sd
from drpose.reporting.sweep_tables import table5


def _run(initial: float, refined: float | None) -> dict:
    res = {"initial/mpjpe": initial, "initial/p_mpjpe": initial - 40, "n_samples": 30,
           "initial/mpjpe_framewise": initial + 5, "initial/p_mpjpe_framewise": initial - 35}
    if refined is not None:
        res.update({"j_agg/mpjpe": refined, "j_agg/p_mpjpe": refined - 40, "j_agg/mpjpe_framewise": refined + 5,
                    "j_agg/p_mpjpe_framewise": refined - 35})
    return res


def _write(folder, name: str, res: dict) -> str:
    (folder / name).write_text(json.dumps(res))
    return name


def _seed_files(folder, seed: int, initial: float, sgct: float, prm: float, val=(80.0, 70.0, 60.0)) -> list[str]:
    names = [_write(folder, f"cmu_detector_s{seed}_h1k1.json", _run(initial, prm)),
             _write(folder, f"cmu_detector_s{seed}_sgct.json", _run(initial, sgct))]
    (folder / f"cmu_detector_s{seed}_h1k1_per_action.csv").write_text("action,n,initial/mpjpe,j_agg/mpjpe\nJump,30,142,130\n")
    # predictor epochs 1-2 (2 kept), refiner epochs 1-2 (1 kept)
    (folder / f"cmu_detector_s{seed}_h1k1_val.csv").write_text(
        f"stage,epoch,val_mpjpe,selected\npredictor,1,{val[0] + 9},0\npredictor,2,{val[0]},1\n"
        f"refiner,1,{val[2]},1\nrefiner,2,{val[2] + 3},0\n")
    (folder / f"cmu_detector_s{seed}_sgct_val.csv").write_text(f"stage,epoch,val_mpjpe,selected\nrefiner,1,{val[1]},1\n")
    return names + [f"cmu_detector_s{seed}_h1k1_per_action.csv", f"cmu_detector_s{seed}_h1k1_val.csv",
                    f"cmu_detector_s{seed}_sgct_val.csv"]


def _manifest(folder, names) -> None:
    (folder / "manifest.txt").write_text("# test invocation\n" + "\n".join(names) + "\n")


def test_mean_sd_by_hand():
    assert mean_sd([130.0, 131.0, 135.0]) == "132.0 ± 2.6"  # sd = sqrt((4 + 1 + 9) / 2)
    assert mean_sd([125.04]) == "125.0"
    assert mean_sd([]) == ""


def test_headline_over_seeds_with_paired_differences(tmp_path, capsys):
    names = []
    for seed, (initial, sgct, prm) in zip((1, 2, 3), ((140.0, 126.0, 130.0), (142.0, 128.0, 131.0), (144.0, 127.0, 135.0))):
        names += _seed_files(tmp_path, seed, initial, sgct, prm, val=(80.0 + seed, 70.0, 60.0 + 2 * seed))
    _manifest(tmp_path, names)
    assert main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "seeds 1 2 3" in out
    assert "| DC-GCT (initial predictor) | 142.0 ± 2.0 (147.0 ± 2.0) | 102.0 ± 2.0 (107.0 ± 2.0) | 82.0 ± 1.0 | 3 |" in out
    assert "| DC-GCT + SGCT | 127.0 ± 1.0 (132.0 ± 1.0) |" in out
    assert "| DC-GCT + SGCT + PRM (DRPose) | 132.0 ± 2.6 (137.0 ± 2.6) | 92.0 ± 2.6 (97.0 ± 2.6) | 64.0 ± 2.0 | 3 |" in out
    # PRM - SGCT per seed: +4 +3 +8 -> 5.0 ± 2.6
    assert "| DC-GCT + SGCT + PRM (DRPose) − DC-GCT + SGCT | +4.0 +3.0 +8.0 | 5.0 ± 2.6 |" in out


def test_h10_rows_over_seeds_with_oracles_labelled(tmp_path, capsys):
    names = []
    for seed, jagg in ((1, 120.0), (2, 122.0)):
        names += _seed_files(tmp_path, seed, 130.0, 126.0, 125.0)
        res = {f"{k}/{m}": v + d for k, v in (("p_agg", 124.0), ("j_agg", jagg), ("oracle_j_best", 110.0))
               for m, d in (("mpjpe", 0), ("mpjpe_framewise", 5), ("p_mpjpe", -40))} | {"n_samples": 30}
        names.append(_write(tmp_path, f"cmu_detector_s{seed}_h10k1.json", res))
    _manifest(tmp_path, names)
    assert main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "H=10, K=1, 30 test poses, seeds 1 2:" in out
    assert "| Aggregate (J-Agg, JPMA) | 121.0 ± 1.4 (126.0 ± 1.4) | 81.0 ± 1.4 | 120.0 / 122.0 |" in out  # sd = sqrt(2)
    assert "| Average (P-Agg) | 124.0 ± 0.0 (129.0 ± 0.0) |" in out
    assert "| *oracle: best joint of H (J-Best)* | 110.0 ± 0.0" in out


def test_only_the_manifest_files_are_read(tmp_path, capsys):
    names = _seed_files(tmp_path, 1, 142.0, 133.0, 130.0)
    # A committed file of an earlier run, with another predictor: not in this invocation's manifest.
    _write(tmp_path, "cmu_detector_table4_htnet_sgct.json", _run(150.0, 139.0))
    _write(tmp_path, "cmu_gt_s1_h1k1.json", _run(131.0, 121.0))
    _manifest(tmp_path, names)
    files = Files(tmp_path)
    assert files.seeds("gt") == [] and not files.has("cmu_detector_table4_htnet_sgct.json")
    assert main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "Table 4" not in out and "Ground-truth 2D" not in out and "manifest.txt" in out
    (tmp_path / "manifest.txt").unlink()
    assert Files(tmp_path).seeds("gt") == [1]  # without a manifest: every file, and said so
    assert "no manifest.txt" in Files(tmp_path).source


def test_a_manifest_naming_a_missing_file_is_refused(tmp_path):
    _manifest(tmp_path, ["cmu_detector_s1_h1k1.json"])
    with pytest.raises(FileNotFoundError, match="lists files that are not in"):
        Files(tmp_path)


def test_table4_rows_and_different_predictors(tmp_path, capsys):
    names = _seed_files(tmp_path, 1, 142.0, 133.5, 130.0)
    names += [_write(tmp_path, "cmu_detector_table4_htnet_sgct_prm.json", _run(150.0, 137.25)),
              _write(tmp_path, "cmu_detector_table4_htnet_sgct.json", _run(150.0, 139.0))]
    _manifest(tmp_path, names)
    rows = ablation_rows(Files(tmp_path), "detector", 1)
    assert [(r["predictor"], r["refiner"]) for r in rows] == [
        ("dcgct", "none"), ("dcgct", "sgct"), ("dcgct", "sgct_prm"),
        ("htnet", "none"), ("htnet", "sgct"), ("htnet", "sgct_prm")]
    assert main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| dcgct | none | 142.0 | 142.0 | 102.0 |" in out  # the predictor alone: initial = "refined"
    assert "| htnet | sgct_prm | 150.0 | 137.2 | 97.2 |" in out
    _write(tmp_path, "cmu_detector_table4_htnet_sgct.json", _run(149.0, 139.0))
    with pytest.raises(ValueError, match="the htnet runs of protocol detector have different initial predictors"):
        ablation_rows(Files(tmp_path), "detector", 1)


def test_sgct_run_with_another_predictor_is_refused(tmp_path):
    names = _seed_files(tmp_path, 1, 142.0, 133.5, 130.0)
    _write(tmp_path, "cmu_detector_s1_sgct.json", _run(141.0, 133.5))
    _manifest(tmp_path, names)
    with pytest.raises(ValueError, match="seed 1 of protocol detector: its refiners were trained on different initial predictors"):
        main([str(tmp_path)])


def test_table5_labels_the_validation_chosen_step():
    rows = [{"sampler.H": "10", "sampler.K": "100", "p_agg/mpjpe": "60.0", "j_agg/mpjpe": "58.0",
             "val_stop/p_agg/mpjpe": "55.0", "val_stop/p_agg/step": "74", "val_stop/j_agg/mpjpe": "54.0",
             "val_stop/j_agg/step": "70"}]
    out = table5(rows)
    assert "| Average (P-Agg), step chosen on validation | 55.0 (step 74) |" in out
    assert "| Aggregate (J-Agg, JPMA), step chosen on validation | 54.0 (step 70) |" in out
    assert "applied unchanged to these test poses" in out
    assert "chosen on validation" not in table5([{k: v for k, v in rows[0].items() if "val_stop" not in k}])


def test_temporal_protocol_gets_its_own_section_with_smoothness(tmp_path, capsys):
    """reproduce_cmu.sh TEMPORAL=1 writes cmu_detector-temporal_*: its own section, the TCN named as the
    initial predictor, and MPJPE / MPJVE / acceleration error (mean ± sd by hand) over the seeds."""
    names = []
    for seed, (vel, acc) in zip((1, 2), ((20.0, 30.0), (22.0, 34.0))):
        res = {**_run(140.0 + seed, 130.0 + seed), "p_agg/mpjpe": 130.0 + seed}
        res |= {"initial/mpjve": vel - 4, "initial/accel_error": acc - 6, "p_agg/mpjve": vel, "p_agg/accel_error": acc}
        names.append(_write(tmp_path, f"cmu_detector-temporal_s{seed}_h1k1.json", res))
        (tmp_path / f"cmu_detector-temporal_s{seed}_h1k1_per_action.csv").write_text(
            "action,n,initial/mpjpe,j_agg/mpjpe\nJump,30,142,130\n")
        names.append(f"cmu_detector-temporal_s{seed}_h1k1_per_action.csv")
    _manifest(tmp_path, names)
    assert main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "## Detected 2D, temporal (TCN, 27 frames)" in out and "## Detected 2D (headline)" not in out
    assert "| TCN (initial predictor) | 141.5 ± 0.7" in out  # sd of (141, 142) = 0.707
    assert "| refined (TCN + SGCT + PRM (DRPose)) | 131.5 ± 0.7 | 21.0 ± 1.4 | 32.0 ± 2.8 |" in out
    assert "| initial predictor (TCN) | 141.5 ± 0.7 | 17.0 ± 1.4 | 26.0 ± 2.8 |" in out


def _stored(res: dict, refiner: str) -> dict:
    return {**res, "models": {"predictor": "dcgct", "refiner": refiner}}


def test_rows_are_labelled_by_the_refiner_each_file_stores(tmp_path, capsys):
    """A recipe of SGCT alone (h1k1 stores refiner sgct) with SGCT + PRM beside it (COMPARE=sgct_prm): the
    values go to the rows their files' stored refiners name, whatever the role in the file name."""
    names = []
    for seed, (sgct, prm) in zip((1, 2), ((126.0, 130.0), (128.0, 133.0))):
        names += [_write(tmp_path, f"cmu_detector_s{seed}_h1k1.json", _stored(_run(140.0, sgct), "sgct")),
                  _write(tmp_path, f"cmu_detector_s{seed}_sgct_prm.json", _stored(_run(140.0, prm), "sgct_prm"))]
        (tmp_path / f"cmu_detector_s{seed}_h1k1_per_action.csv").write_text("action,n,initial/mpjpe,j_agg/mpjpe\nJump,30,140,126\n")
        names.append(f"cmu_detector_s{seed}_h1k1_per_action.csv")
        h10 = {f"j_agg/{m}": prm - 2 + d for m, d in (("mpjpe", 0), ("mpjpe_framewise", 5), ("p_mpjpe", -40))}
        names.append(_write(tmp_path, f"cmu_detector_s{seed}_sgct_prm_h10k1.json", {**h10, "n_samples": 30}))
    _manifest(tmp_path, names)
    assert main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "the recipe (`cmu_detector_s<seed>_h1k1.json`): DC-GCT + SGCT" in out
    assert "| DC-GCT + SGCT | 127.0 ± 1.4 (132.0 ± 1.4) |" in out  # mean of 126, 128; sd sqrt(2)
    assert "| DC-GCT + SGCT + PRM (DRPose) | 131.5 ± 2.1 (136.5 ± 2.1) |" in out  # 130, 133: sd 3/sqrt(2)
    assert "| DC-GCT + SGCT + PRM (DRPose) − DC-GCT + SGCT | +4.0 +5.0 | 4.5 ± 0.7 |" in out
    assert "DC-GCT + SGCT + PRM (DRPose) at H=10, K=1, 30 test poses, seeds 1 2:" in out
    assert "| Aggregate (J-Agg, JPMA) | 129.5 ± 2.1" in out


def test_a_file_whose_stored_refiner_contradicts_its_name_is_refused(tmp_path):
    names = [_write(tmp_path, "cmu_detector_s1_h1k1.json", _stored(_run(140.0, 126.0), "sgct")),
             _write(tmp_path, "cmu_detector_s1_sgct_prm.json", _stored(_run(140.0, 130.0), "sgct"))]
    _manifest(tmp_path, names)
    with pytest.raises(ValueError, match="cmu_detector_s1_sgct_prm.json: its results.json stores refiner 'sgct'"):
        main([str(tmp_path)])
    _write(tmp_path, "cmu_detector_s1_sgct_prm.json", _stored(_run(140.0, 130.0), "sgct_prm"))
    names.append(_write(tmp_path, "cmu_detector_s1_sgct.json", _stored(_run(140.0, 126.5), "sgct")))
    _manifest(tmp_path, names)
    with pytest.raises(ValueError, match="has two runs of refiner 'sgct'"):
        main([str(tmp_path)])
