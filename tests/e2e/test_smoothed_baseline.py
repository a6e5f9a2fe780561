"""eval.smooth: the smoother is chosen on the validation split, stored beside the checkpoint, applied to the
test split; it is never chosen on the test set, and a checkpoint with other weights refuses the stored choice."""

from __future__ import annotations

import json
import math

import pytest
import torch

from conftest import compose

COMMON = ["sampler.H=2", "sampler.K=1", "logger=none", "trainer.enable_progress_bar=false", "eval.figures=0"]


def test_smoother_chosen_on_validation_then_applied_to_test(tmp_path, tiny_run):
    from drpose.checkpoints.files import load_checkpoint, save_checkpoint
    from drpose.cli.eval import evaluate
    from drpose.errors import UserError
    from drpose.inference.smoothing import SMOOTHERS

    # The predictor checkpoint of the tiny run: its one reduction, the initial pose, is what gets smoothed (the
    # refiner of a one-epoch run is too far from converged for a smoother to be meaningful).
    ckpt = tiny_run / "checkpoints" / "predictor" / "predictor.ckpt"
    with pytest.raises(UserError, match="validation split only"):
        evaluate(compose("eval", tmp_path / "bad", [f"ckpt_path={ckpt}", *COMMON, "eval.smooth=fit"]))
    with pytest.raises(UserError, match="no .*predictor.smooth.json"):
        evaluate(compose("eval", tmp_path / "none", [f"ckpt_path={ckpt}", *COMMON, "eval.smooth=val"]))

    val = evaluate(compose("eval", tmp_path / "v", [f"ckpt_path={ckpt}", *COMMON, "eval.split=val",
                                                    "eval.smooth=fit"]))
    stored = json.loads((ckpt.parent / "predictor.smooth.json").read_text())
    assert stored["split"] == "val" and stored["method"] in SMOOTHERS and stored["reduction"] == "initial"
    assert val["smooth"]["method"] == stored["method"] and val["smooth"]["params"] == stored["params"]
    # the chosen one is the best of every candidate tried on these validation poses (frame-wise MPJPE)
    assert stored["value"] == min(t["mpjpe"] for t in stored["tried"])
    assert val["smooth/initial/mpjpe_framewise"] == pytest.approx(stored["value"], rel=1e-6)

    test = evaluate(compose("eval", tmp_path / "t", [f"ckpt_path={ckpt}", *COMMON, "eval.smooth=val"]))
    for red in ("initial",):
        for key in ("mpjpe", "mpjpe_framewise", "mpjve", "mpjve_framewise", "accel_error", "accel_error_framewise"):
            assert math.isfinite(test[f"smooth/{red}/{key}"]), (red, key)
    assert test["smooth"]["chosen_on"] == "val"

    raw = load_checkpoint(ckpt)  # retrained weights: the stored choice no longer applies
    raw["state_dict"] = {k: v + 1.0 if v.is_floating_point() else v for k, v in raw["state_dict"].items()}
    save_checkpoint(raw, ckpt)
    with pytest.raises(UserError, match="another version"):
        evaluate(compose("eval", tmp_path / "t2", [f"ckpt_path={ckpt}", *COMMON, "eval.smooth=val"]))
    assert torch.is_tensor(next(iter(raw["state_dict"].values())))
