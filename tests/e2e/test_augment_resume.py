"""The augmentation end to end at tiny size: ``augment=all`` reaches the training rows of both stages (and no
other split), and a run killed mid-epoch in stage 2 then resumed ends with the uninterrupted run's numbers
(the pattern of tests/e2e/test_resume.py)."""

from __future__ import annotations

import signal

import pytest
import torch
from hydra.utils import instantiate

from conftest import TINY, compose
from test_resume import _metrics, _run, _signal_at

AUGMENT = ("augment=all", "augment.p=0.5")


def test_the_augment_group_reaches_the_training_rows_only(tmp_path):
    cfg = compose("train", tmp_path, [*TINY, *AUGMENT])
    assert cfg.augment.p == 0.5 and cfg.augment.yaw.enabled
    dm = instantiate(cfg.data)
    assert dm.augments_training()
    batch = next(iter(dm.train_dataloader()))
    share = batch["augmented"].float().mean().item()
    assert 0.2 < share < 0.8
    assert "augmented" not in next(iter(dm.evaluation_loader("test")))
    default = compose("train", tmp_path / "default", list(TINY))
    assert default.augment.p == 0.0 and not instantiate(default.data).augments_training()
    evaluation = compose("eval", tmp_path / "eval", ["data=synthetic"])
    assert evaluation.data.augment is None  # eval.py has no augment group


@pytest.fixture(scope="module")
def augmented_reference(tmp_path_factory) -> dict[str, float]:
    tmp = tmp_path_factory.mktemp("augmented_reference")
    proc = _run(tmp, tmp / "run", *AUGMENT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    ckpt = tmp / "run" / "checkpoints"
    frozen = torch.load(ckpt / "predictor" / "predictor.ckpt", weights_only=True)["state_dict"]
    final = torch.load(ckpt / "refiner" / "refiner.ckpt", weights_only=True)["state_dict"]
    assert all(torch.equal(v, final[k]) for k, v in frozen.items())  # stage 2 left the predictor as it was
    return _metrics(tmp / "run")


@pytest.mark.slow  # two trainings (~1 min): make test-slow; the resume of unaugmented runs is in make test (test_resume.py)
def test_augmented_run_killed_in_stage_two_then_resumed_matches(tmp_path, augmented_reference):
    run = tmp_path / "run"
    killed = _run(tmp_path, run, *AUGMENT, *_signal_at("drpose", epoch=1, batch=2, signum="SIGKILL"))
    assert killed.returncode == -signal.SIGKILL
    assert (run / "checkpoints" / "refiner" / "last.ckpt").is_file()
    resumed = _run(tmp_path, tmp_path / "fresh", *AUGMENT, f"ckpt_path={run}")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert _metrics(run) == augmented_reference
    assert torch.isfinite(torch.tensor(list(augmented_reference.values()))).all()
