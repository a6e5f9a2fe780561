"""Each command reads its checkpoint once and composes no second config (issue 23's "settings read once")."""

from __future__ import annotations

import pytest
import torch
from hydra._internal.hydra import Hydra
from test_predict import run_predict

from conftest import compose


@pytest.fixture
def counted(monkeypatch):
    """Counts of torch.load calls and Hydra compositions (every one, hydra.main's and the compose API's, goes
    through Hydra.compose_config) made from here on."""
    counts = {"torch.load": 0, "compose": 0}
    load, compose_config = torch.load, Hydra.compose_config

    def counting_load(*args, **kwargs):
        counts["torch.load"] += 1
        return load(*args, **kwargs)

    def counting_compose(*args, **kwargs):
        counts["compose"] += 1
        return compose_config(*args, **kwargs)

    monkeypatch.setattr(torch, "load", counting_load)
    monkeypatch.setattr(Hydra, "compose_config", counting_compose)
    return counts


def test_eval_reads_the_checkpoint_once(tmp_path, tiny_run, counted):
    from drpose.cli.eval import evaluate

    ckpt = tiny_run / "checkpoints" / "refiner" / "refiner.ckpt"
    cfg = compose("eval", tmp_path, [f"ckpt_path={ckpt}", "sampler.H=2", "sampler.K=2", "data.limit=16",
                                     "logger=none", "eval.figures=0", "trainer.enable_progress_bar=false"])
    counted.update({"torch.load": 0, "compose": 0})  # the composition above is hydra.main's one
    evaluate(cfg)
    assert counted == {"torch.load": 1, "compose": 0}


def test_predict_reads_the_checkpoint_once(tmp_path, tiny_run, counted):
    run_predict(tmp_path, tiny_run / "checkpoints" / "refiner" / "refiner.ckpt")
    assert counted == {"torch.load": 1, "compose": 1}  # run_predict's composition stands for hydra.main's
