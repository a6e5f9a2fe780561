"""End-to-end behaviour of train.py / eval.py: every predictor/refiner pair trains, eval reproduces the
training run's test numbers, checkpoints are self-contained and validated."""

from __future__ import annotations

import json
import math

import pytest
import torch

from conftest import TINY, compose

PREDICTORS = ("dcgct", "htnet", "mlp")
REFINERS = ("sgct_prm", "sgct", "none")
MODES = ("initial", "p_agg", "j_agg", "oracle_p_best", "oracle_j_best")


def _train(tmp_path, *extra):
    from drpose.cli.train import train

    cfg = compose("train", tmp_path, [*TINY, *extra])
    return train(cfg), cfg


# Shallower networks keep the nine pairs quick; every architecture's full-size build is tested in test_models.
SHALLOW = {"dcgct": ["predictor.depth=1"], "htnet": ["predictor.depth=1"], "mlp": [],
           "sgct_prm": ["refiner.num_layers=2"], "sgct": ["refiner.num_layers=2"], "none": []}


# Each predictor and each refiner once in make test; the other six pairs in make test-slow.
DIAGONAL = {("dcgct", "sgct_prm"), ("htnet", "sgct"), ("mlp", "none")}
PAIRS = [pytest.param(p, r, marks=() if (p, r) in DIAGONAL else pytest.mark.slow) for p in PREDICTORS for r in REFINERS]


@pytest.mark.parametrize(("predictor", "refiner"), PAIRS)
def test_train_every_pair(tmp_path, predictor, refiner):
    results, cfg = _train(tmp_path, f"predictor={predictor}", f"refiner={refiner}", *SHALLOW[predictor], *SHALLOW[refiner])
    run = tmp_path / "train_run"
    saved = json.loads((run / "results.json").read_text())
    assert saved["n_samples"] == 2 * 12 * 4  # two test people x one clip x 12 frames x 4 cameras
    modes = ("initial",) if refiner == "none" else MODES
    for mode in modes:
        for key in ("mpjpe", "p_mpjpe", "mpjpe_framewise", "p_mpjpe_framewise"):
            assert math.isfinite(saved[f"{mode}/{key}"]) and saved[f"{mode}/{key}"] > 0
    if refiner == "none":
        assert "p_agg/mpjpe" not in saved
        assert (run / "checkpoints/predictor/predictor.ckpt").is_file()
    else:
        assert (run / "checkpoints/refiner/refiner.ckpt").is_file()
        # P-Best picks per pose, so it can never be worse than the hypothesis mean of the same poses...
        # ...frame-wise; and J-Best is never worse than P-Best (a pose is a choice of joints).
        assert saved["oracle_j_best/mpjpe_framewise"] <= saved["oracle_p_best/mpjpe_framewise"] + 1e-9
    assert (run / "per_action.csv").read_text().startswith("action,")
    assert list((run / "figures").glob("*.png"))


def test_eval_reproduces_training_results(tmp_path):
    from drpose.cli.eval import evaluate

    train_results, _ = _train(tmp_path / "t")
    ckpt = train_results["checkpoint"]
    cfg = compose("eval", tmp_path / "e", [f"ckpt_path={ckpt}", "sampler.H=2", "sampler.K=2", "logger=none",
                                           "trainer.enable_progress_bar=false", "eval.figures=0"])
    eval_results = evaluate(cfg)
    for key, value in train_results.items():
        if isinstance(value, float):
            assert eval_results[key] == pytest.approx(value, abs=1e-9), key


def test_eval_data_override_and_bad_key(tmp_path):
    from drpose.cli.eval import evaluate

    train_results, _ = _train(tmp_path / "t", "refiner=none")
    ckpt = train_results["checkpoint"]
    base = [f"ckpt_path={ckpt}", "logger=none", "trainer.enable_progress_bar=false", "eval.figures=0"]
    res = evaluate(compose("eval", tmp_path / "e", [*base, "data.test_subjects=[S9]"]))
    assert res["n_samples"] == 12 * 4
    from drpose.errors import UserError

    with pytest.raises(UserError, match="data.noise is not an option of the checkpoint's dataset"):
        evaluate(compose("eval", tmp_path / "e2", [*base, "data.noise=none"]))


def test_eval_on_the_validation_split(tmp_path):
    """eval.split=val evaluates the validation people; MPJPE checked by hand on the predictor's output."""
    from drpose.cli.eval import evaluate
    from drpose.lit.loading import load_drpose

    train_results, cfg = _train(tmp_path / "t", "refiner=none")
    base = [f"ckpt_path={train_results['checkpoint']}", "logger=none", "trainer.enable_progress_bar=false",
            "eval.figures=0"]
    res = evaluate(compose("eval", tmp_path / "e", [*base, "eval.split=val"]))
    val_subjects = list(cfg.data.val_subjects)
    assert res["split"] == "val" and res["n_samples"] == len(val_subjects) * 12 * 4
    module, _ = load_drpose(train_results["checkpoint"])
    from hydra.utils import instantiate

    ds = instantiate(cfg.data).dataset("val")
    x, y = ds.tensors["pose_2d"], ds.tensors["pose_3d"]
    with torch.inference_mode():
        pred = module.eval().initial(x)
    by_hand = float(((pred - pred[:, :1]) - (y - y[:, :1])).norm(dim=-1).mean()) * 1000.0
    assert res["initial/mpjpe_framewise"] == pytest.approx(by_hand, rel=1e-5)
    # Another validation split than the one the checkpoint was trained with may hold training frames: refused.
    from drpose.errors import UserError

    with pytest.raises(UserError, match=r"eval.split=val: .*val_clip_every=2.* trained with \(val_clip_every=0"):
        evaluate(compose("eval", tmp_path / "e2", [*base, "eval.split=val", "data.val_clip_every=2"]))
    assert res["initial/mpjpe_framewise"] != pytest.approx(train_results["initial/mpjpe_framewise"], rel=1e-3)
    with pytest.raises(ValueError, match="eval.split=train: expected one of test, val"):
        evaluate(compose("eval", tmp_path / "e2", [*base, "eval.split=train"]))


def test_checkpoint_of_another_architecture_names_the_keys(tmp_path):
    from drpose.checkpoints.files import load_checkpoint, save_checkpoint
    from drpose.lit.loading import load_drpose

    train_results, _ = _train(tmp_path, "predictor=mlp", "refiner=sgct")
    ckpt = load_checkpoint(train_results["checkpoint"])
    ckpt["cfg"]["refiner"]["num_layers"] = 4  # the weights of layer 4 are now unexpected
    bad = tmp_path / "other.ckpt"
    save_checkpoint(ckpt, bad)
    with pytest.raises(ValueError, match=r"does not fit predictor=mlp refiner=sgct: unexpected keys: refiner\..*4"):
        load_drpose(bad)
    torch.save({"state_dict": {}}, tmp_path / "foreign.ckpt")
    with pytest.raises(ValueError, match="holds no resolved config"):
        load_drpose(tmp_path / "foreign.ckpt")
    (tmp_path / "garbage.ckpt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="cannot read checkpoint .*garbage.ckpt safely"):
        load_drpose(tmp_path / "garbage.ckpt")


def test_predictor_ckpt_skips_stage_one(tmp_path):
    first, _ = _train(tmp_path / "a", "predictor=mlp", "refiner=none")
    second, _ = _train(tmp_path / "b", "predictor=mlp", f"stages.predictor.ckpt={first['checkpoint']}",
                       "refiner=sgct")
    # The frozen predictor is the one given: its test numbers are unchanged.
    assert second["initial/mpjpe"] == pytest.approx(first["initial/mpjpe"], abs=1e-9)
    assert not (tmp_path / "b" / "train_run" / "checkpoints" / "predictor").exists()
