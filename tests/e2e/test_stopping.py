"""sampler.stop: the DDIM step is chosen on the validation split's per-step curves, stored beside the
checkpoint and applied to the test split; test numbers never take part in the choice."""

from __future__ import annotations

import json

import pytest
import torch

from conftest import TINY, compose


def _ckpt(path, value: float = 1.0):
    """A checkpoint file with one weight tensor of ``value``, as a command reads it."""
    from drpose.checkpoints.files import save_checkpoint
    from drpose.checkpoints.stored import StoredCheckpoint

    raw = {"kind": "drpose", "cfg": {}, "state_dict": {"w": torch.full((3,), value)}}
    save_checkpoint(raw, path)
    return StoredCheckpoint(path, raw, {}, "drpose")


SAMPLER = {"method": "ddim", "H": 10, "K": 5, "eta": 1.0, "flip": True, "seed": 0}


def _results(split: str, p_curve: list[float], j_curve: list[float]) -> dict:
    return {"split": split, "n_samples": 7,
            "per_step/p_agg/mpjpe": p_curve, "per_step/p_agg/mpjpe_framewise": [v + 100 for v in p_curve],
            "per_step/j_agg/mpjpe": j_curve, "per_step/j_agg/mpjpe_framewise": [v + 100 for v in j_curve]}


def test_choose_step_is_the_earliest_minimum():
    from drpose.evaluation.stopping_step import choose_step

    assert choose_step([5.0, 3.0, 2.0, 2.0, 4.0]) == 3
    assert choose_step([1.0]) == 1
    assert choose_step([9.0, 8.0, 7.0]) == 3  # monotone: the last step


def test_fit_on_validation_then_apply_on_test(tmp_path):
    from drpose.checkpoints.stop_sidecar import sidecar
    from drpose.evaluation.stopping_step import stop_results

    ckpt = _ckpt(tmp_path / "refiner.ckpt")
    val = _results("val", [50.0, 48.0, 47.0, 49.0, 52.0], [45.0, 44.0, 44.5, 46.0, 47.0])
    fitted = stop_results("fit", val, ckpt, SAMPLER)["stop"]
    assert fitted["steps"]["p_agg"] == {"step": 3, "val_mpjpe": 47.0, "last_step_val_mpjpe": 52.0}
    assert fitted["steps"]["j_agg"]["step"] == 2
    stored = json.loads(sidecar(ckpt.path).read_text())
    assert sidecar(ckpt.path).name == "refiner.stop.json" and stored["entries"][0]["split"] == "val"

    # The test curves have their minima elsewhere (step 5 and step 1): the validation steps are used.
    test = _results("test", [60.0, 59.0, 58.0, 57.0, 56.0], [40.0, 41.0, 42.0, 43.0, 44.0])
    out = stop_results("val", test, ckpt, SAMPLER)
    assert out["val_stop/p_agg/step"] == 3 and out["val_stop/p_agg/mpjpe"] == 58.0
    assert out["val_stop/p_agg/mpjpe_framewise"] == 158.0
    assert out["val_stop/j_agg/step"] == 2 and out["val_stop/j_agg/mpjpe"] == 41.0
    assert out["stop"]["chosen_on"] == "val"


def test_the_choice_is_never_made_on_test(tmp_path):
    from drpose.evaluation.stopping_step import check_stop, stop_results

    ckpt = _ckpt(tmp_path / "refiner.ckpt")
    with pytest.raises(ValueError, match="validation split only"):
        check_stop("fit", "test")
    with pytest.raises(ValueError, match="choice is made on 'val' only"):
        stop_results("fit", _results("test", [1.0, 2.0], [1.0, 2.0]), ckpt, SAMPLER)
    with pytest.raises(ValueError, match="applies the validation choice to the test split"):
        check_stop("val", "val")
    with pytest.raises(ValueError, match="expected one of"):
        check_stop("best", "test")


def test_apply_refuses_other_weights_and_other_settings(tmp_path):
    from drpose.evaluation.stopping_step import stop_results

    ckpt = _ckpt(tmp_path / "refiner.ckpt")
    with pytest.raises(FileNotFoundError, match="sampler.stop=fit"):
        stop_results("val", _results("test", [1.0] * 5, [1.0] * 5), ckpt, SAMPLER)
    stop_results("fit", _results("val", [3.0, 1.0, 2.0, 4.0, 5.0], [1.0] * 5), ckpt, SAMPLER)
    with pytest.raises(KeyError, match="no entry for"):
        stop_results("val", _results("test", [1.0] * 20, [1.0] * 20), ckpt, {**SAMPLER, "K": 20})
    ckpt = _ckpt(ckpt.path, value=2.0)  # retrained weights: the stored choice no longer applies
    with pytest.raises(ValueError, match="another version"):
        stop_results("val", _results("test", [1.0] * 5, [1.0] * 5), ckpt, SAMPLER)


@pytest.mark.slow
def test_eval_fit_then_val_end_to_end(tmp_path):
    from drpose.cli.eval import evaluate
    from drpose.cli.train import train

    ckpt = train(compose("train", tmp_path / "t", [*TINY, "predictor=mlp", "refiner.num_layers=1"]))["checkpoint"]
    common = [f"ckpt_path={ckpt}", "sampler.H=2", "sampler.K=3", "logger=none", "trainer.enable_progress_bar=false",
              "eval.figures=0"]
    val = evaluate(compose("eval", tmp_path / "v", [*common, "eval.split=val", "sampler.stop=fit"]))
    chosen = val["stop"]["steps"]
    for red in ("p_agg", "j_agg"):
        curve = val[f"per_step/{red}/mpjpe"]
        assert chosen[red]["step"] == curve.index(min(curve)) + 1
    test = evaluate(compose("eval", tmp_path / "e", [*common, "sampler.stop=val"]))
    for red in ("p_agg", "j_agg"):
        s = chosen[red]["step"]
        assert test[f"val_stop/{red}/step"] == s
        assert test[f"val_stop/{red}/mpjpe"] == test[f"per_step/{red}/mpjpe"][s - 1]
        assert test[f"per_step/{red}/mpjpe"][-1] == pytest.approx(test[f"{red}/mpjpe"], rel=1e-6)  # float sums in another order
    assert test["selection"]["refiner"]["rule"].startswith("lowest validation MPJPE")
