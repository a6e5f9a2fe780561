"""Failure behaviour of the entry points: no validation split, empty splits, unknown config names."""

from __future__ import annotations

import json

import pytest

from conftest import TINY, compose


def test_training_without_validation_split_keeps_last_epoch(tmp_path):
    from drpose.cli.train import train

    cfg = compose("train", tmp_path, [*TINY, "predictor=mlp", "refiner=sgct", "data.val_subjects=[]",
                                      "data.val_clip_every=0"])
    results = train(cfg)
    assert results["n_samples"] == 2 * 12 * 4
    assert not (tmp_path / "train_run" / "checkpoints" / "predictor" / "best.ckpt").exists()
    assert json.loads((tmp_path / "train_run" / "results.json").read_text())["j_agg/mpjpe"] > 0


def test_empty_split_after_filtering_is_named(tmp_path):
    from hydra.utils import instantiate

    dm = instantiate(compose("train", tmp_path, [*TINY, "data.test_subjects=[]"]).data)
    with pytest.raises(ValueError, match="no subjects configured for the test split"):
        dm.setup("test")
    dm = instantiate(compose("train", tmp_path, [*TINY, "data.limit=0"]).data)
    with pytest.raises(ValueError, match="data.limit must be a positive number of rows"):
        dm.setup("test")


def test_unknown_subject_is_named(tmp_path):
    from hydra.utils import instantiate

    cfg = compose("train", tmp_path, [*TINY, "data.test_subjects=[S99]"])
    with pytest.raises(Exception, match="S99"):
        instantiate(cfg.data).setup("test")


def test_unknown_config_name_lists_the_options(tmp_path):
    from hydra.errors import MissingConfigException

    with pytest.raises(MissingConfigException, match=r"(?s)predictor/resnet.*dcgct.*htnet.*mlp"):
        compose("train", tmp_path, ["predictor=resnet"])


def test_training_into_a_used_run_folder_is_refused(tmp_path):
    from drpose.cli.train import train

    overrides = [*TINY, "predictor=mlp", "refiner=none"]
    train(compose("train", tmp_path, overrides))
    with pytest.raises(FileExistsError, match="already holds checkpoints of an earlier run: resume it with ckpt_path="):
        train(compose("train", tmp_path, overrides))
