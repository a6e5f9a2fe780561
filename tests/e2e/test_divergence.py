"""A diverging run stops with the stage, epoch and step named, exits non-zero, and its last.ckpt holds
finite weights (callbacks/divergence.py). Runs train.py as a subprocess on the tiny synthetic config."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import torch

from drpose.errors import DIVERGED_EXIT

from conftest import REPO, TINY


def _train(tmp_path: Path, *extra: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO / "tests"), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, str(REPO / "train.py"), *TINY, "predictor=mlp", "predictor.hidden=64",
           "stages.predictor.max_epochs=2", "stages.refiner.max_epochs=2", "eval.figures=0",
           f"hydra.run.dir={tmp_path / 'run'}", f"paths.cache_dir={tmp_path / 'cache'}",
           f"paths.log_dir={tmp_path / 'outputs'}", *extra]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)


def _finite_state(path: Path) -> dict[str, torch.Tensor]:
    state = torch.load(path, map_location="cpu", weights_only=True)["state_dict"]
    bad = [k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    assert not bad, f"{path}: non-finite tensors {bad[:5]}"
    return state


def test_huge_learning_rate_stops_the_predictor_stage(tmp_path) -> None:
    proc = _train(tmp_path, "+callbacks.blow._target_=divergence_callbacks.HugeLearningRateAt",
                  "+callbacks.blow.kind=predictor", "+callbacks.blow.epoch=1")
    assert proc.returncode == DIVERGED_EXIT, proc.stderr[-3000:]
    line = next(x for x in proc.stderr.splitlines() if x.startswith("error: "))
    assert "predictor stage diverged at epoch 1, step " in line, line
    assert "holds the last finite state" in line and "Traceback" not in proc.stderr
    ckpt = tmp_path / "run" / "checkpoints" / "predictor" / "last.ckpt"
    _finite_state(ckpt)
    assert not (tmp_path / "run" / "checkpoints" / "refiner").exists()  # stage 2 never started


def test_poisoned_batch_stops_the_refiner_stage(tmp_path) -> None:
    proc = _train(tmp_path, "+callbacks.poison._target_=divergence_callbacks.PoisonBatchAt",
                  "+callbacks.poison.kind=drpose", "+callbacks.poison.epoch=1", "+callbacks.poison.batch=1")
    assert proc.returncode == DIVERGED_EXIT, proc.stderr[-3000:]
    line = next(x for x in proc.stderr.splitlines() if x.startswith("error: "))
    # Epoch 1 of 2 batches per epoch (160 rows, batch 64, last batch dropped or not): step 2 or 3.
    assert "refiner stage diverged at epoch 1, step " in line and "batch['pose_2d'] of batch 1 holds 1 NaN/inf" in line, line
    state = _finite_state(tmp_path / "run" / "checkpoints" / "refiner" / "last.ckpt")
    assert any(k.startswith("refiner.") for k in state)


def test_checkpoint_io_refuses_non_finite_weights(tmp_path) -> None:
    """The last guard: Lightning's checkpoint writer never writes NaN weights over a checkpoint."""
    import pytest

    from drpose.checkpoints.files import AtomicCheckpointIO
    from drpose.errors import TrainingDiverged

    path = tmp_path / "last.ckpt"
    path.write_bytes(b"previous")
    state = {"w": torch.tensor([1.0, float("nan")]), "n": torch.tensor([3])}
    with pytest.raises(TrainingDiverged, match=r"not writing .*last.ckpt: tensors \['w'\] hold NaN/inf \(epoch 4, step 9\)"):
        AtomicCheckpointIO().save_checkpoint({"state_dict": state, "epoch": 4, "global_step": 9}, path)
    assert path.read_bytes() == b"previous"
    AtomicCheckpointIO().save_checkpoint({"state_dict": {"w": torch.ones(2)}}, path)
    assert torch.load(path, weights_only=True)["state_dict"]["w"].tolist() == [1.0, 1.0]
