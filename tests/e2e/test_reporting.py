"""What the entry points report: which checkpoint was kept and why, the value returned to Hydra (never a
test number), the raw validation file of a run, and the Human3.6M paper protocol (no validation split)."""

from __future__ import annotations

import csv
import json

import pytest

from conftest import TINY, compose


def test_selection_validation_file_and_objective(tmp_path):
    from drpose.cli.train import objective, train
    from drpose.reporting.cmu_tables import validation_csv

    cfg = compose("train", tmp_path, [*TINY, "predictor=mlp", "refiner=sgct", "refiner.num_layers=1", "logger=csv",
                                      "stages.predictor.max_epochs=2", "stages.refiner.max_epochs=2"])
    results = train(cfg)
    run = tmp_path / "train_run"
    stored = json.loads((run / "results.json").read_text())
    assert stored["selection"] == results["selection"]
    # the models the reports label their rows with (drpose.reporting.cmu_tables): this run's config names
    assert stored["models"] == {"predictor": "mlp", "refiner": "sgct"}
    rows = list(csv.DictReader(validation_csv(run).splitlines()))
    for stage in ("predictor", "refiner"):
        sel = results["selection"][stage]
        assert sel["rule"].startswith("lowest validation MPJPE") and sel["max_epochs"] == 2
        mine = [r for r in rows if r["stage"] == stage]
        assert [int(r["epoch"]) for r in mine] == [1, 2]
        best = min(mine, key=lambda r: float(r["val_mpjpe"]))
        # The kept epoch is the lowest of the logged validation curve, and it is the one marked.
        assert sel["epoch"] == int(best["epoch"]) and [r["selected"] for r in mine].count("1") == 1
        assert best["selected"] == "1" and sel["val_mpjpe"] == pytest.approx(float(best["val_mpjpe"]), abs=1e-4)
    assert objective(results) == results["selection"]["refiner"]["val_mpjpe"]
    assert objective(results) != results["j_agg/mpjpe"]
    assert results["training_wall_time_s"]["predictor"] > 0 and results["training_wall_time_s"]["refiner"] > 0


def test_no_validation_split_keeps_the_last_epoch_and_returns_nothing(tmp_path):
    from drpose.cli.train import objective, train

    cfg = compose("train", tmp_path, [*TINY, "predictor=mlp", "refiner=sgct", "refiner.num_layers=1",
                                      "data.val_subjects=[]", "data.val_clip_every=0", "stages.refiner.max_epochs=2"])
    results = train(cfg)
    sel = results["selection"]["refiner"]
    assert sel["rule"].startswith("last epoch (the dataset has no validation split")
    assert sel["epoch"] == 2 and sel["val_mpjpe"] is None
    assert objective(results) is None


def test_eval_returns_a_value_only_for_the_validation_split():
    from drpose.cli.eval import objective

    assert objective({"split": "test", "j_agg/mpjpe": 50.0}) is None
    assert objective({"split": "val", "j_agg/mpjpe": 50.0, "initial/mpjpe": 60.0}) == 50.0
    assert objective({"split": "val", "initial/mpjpe": 60.0}) == 60.0


def test_h36m_paper_protocol_trains_on_every_clip(tmp_path):
    """data.val_clip_every=0: every clip of S1 S5 S6 S7 S8 is training, there is no validation split."""
    from test_data_videopose import h36m_config, make_files

    from drpose.geometry.calibration import packaged_h36m_cameras

    clips = {s: {f"Walking {i}": 3 + i for i in range(10)} for s in ("S1", "S5", "S6", "S7", "S8", "S9", "S11")}
    make_files(tmp_path / "h36m", clips=clips)
    (tmp_path / "h36m_cameras.json").write_text(packaged_h36m_cameras().read_text())
    every_clip = 4 * sum(3 + i for i in range(10))  # frames of one subject x 4 cameras
    default = h36m_config(tmp_path)
    assert default.has_split("val") and default.held_out_clips()["S1"] == ["Walking 9"]
    assert len(default.load_split("train")) == 5 * (every_clip - 4 * 12)
    paper = h36m_config(tmp_path, val_clip_every=0)
    assert not paper.has_split("val") and paper.held_out_clips() == {}
    assert len(paper.load_split("train")) == 5 * every_clip


def test_3dhp_plain_mpjpe_is_the_frame_mean_and_the_sequence_mean_is_named():
    """Sequence TS1: 1 pose 10 mm off, TS2: 3 poses 20 mm off -> frames (10 + 3 * 20) / 4 = 17.5, sequences 15."""
    import torch

    from drpose.data.datamodule import PoseDataModule
    from drpose.data.mpi3dhp import MPIINF3DHPDataModule
    from drpose.evaluation.evaluator import PoseEvaluator

    assert MPIINF3DHPDataModule.plain_average == "frames" and PoseDataModule.plain_average == "groups"
    target = torch.zeros(4, 17, 3, dtype=torch.float64)
    pred = target.clone()
    pred[0, :, 0] = 0.010
    pred[1:, :, 0] = 0.020
    batch = {"pose_3d": target, "action": torch.tensor([0, 1, 1, 1])}
    for plain, want, other in (("frames", 17.5, ("initial/mpjpe_seqwise", 15.0)), ("groups", 15.0, None)):
        ev = PoseEvaluator(["TS1", "TS2"], plain_average=plain, modes=())
        ev.update(batch, pred, None)
        flat, _ = ev.compute()
        assert flat["initial/mpjpe"] == pytest.approx(want) and flat["initial/mpjpe_framewise"] == pytest.approx(17.5)
        if other:
            assert flat[other[0]] == pytest.approx(other[1])
        else:
            assert "initial/mpjpe_seqwise" not in flat
    with pytest.raises(ValueError, match="plain_average='sequences'"):
        PoseEvaluator(["TS1"], plain_average="sequences")
