"""Interruptions: SIGKILL mid-epoch then ``ckpt_path=<run>`` ends with the same numbers as an uninterrupted
run; SIGINT/SIGTERM save last.ckpt; the same seed gives identical metrics."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from conftest import REPO, TINY

EPOCHS = ("stages.predictor.max_epochs=2", "stages.refiner.max_epochs=3", "eval.figures=0")


def _run(tmp_path: Path, run_dir: Path, *extra: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO / "tests"), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, str(REPO / "train.py"), *TINY, *EPOCHS, f"hydra.run.dir={run_dir}",
           f"paths.cache_dir={tmp_path / 'cache'}", f"paths.log_dir={tmp_path / 'outputs'}", *extra]
    # A shell that starts pytest in the background (nohup ... &) hands SIGINT down ignored, and Python then
    # never raises KeyboardInterrupt: give the child the default disposition, as an interactive run has.
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600,
                          preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _signal_at(kind: str, epoch: int, batch: int, signum: str) -> list[str]:
    return ["+callbacks.stop._target_=interrupt_callbacks.SignalAt", f"+callbacks.stop.kind={kind}",
            f"+callbacks.stop.epoch={epoch}", f"+callbacks.stop.batch={batch}", f"+callbacks.stop.signum={signum}"]


def _metrics(run_dir: Path) -> dict[str, float]:
    res = json.loads((run_dir / "results.json").read_text())
    return {k: v for k, v in res.items() if isinstance(v, float)}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict[str, float]:
    tmp = tmp_path_factory.mktemp("reference")
    proc = _run(tmp, tmp / "run")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return _metrics(tmp / "run")


# make test-slow: in make test, the SIGKILL test below implies it (its killed run retrains stage 1 from the same
# seed, and the resumed result must equal the reference to the last bit).
@pytest.mark.slow
def test_same_seed_gives_identical_metrics(tmp_path, reference):
    proc = _run(tmp_path, tmp_path / "run")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert _metrics(tmp_path / "run") == reference


# Killed in stage 2 in make test (it resumes a finished stage 1 too); killed in stage 1 in make test-slow.
@pytest.mark.parametrize("kind", [pytest.param("predictor", marks=pytest.mark.slow), "drpose"])
def test_sigkill_mid_epoch_then_resume_matches(tmp_path, reference, kind):
    run = tmp_path / "run"
    killed = _run(tmp_path, run, *_signal_at(kind, epoch=1, batch=2, signum="SIGKILL"))
    assert killed.returncode == -signal.SIGKILL
    assert not (run / "results.json").exists()
    stage = "predictor" if kind == "predictor" else "refiner"
    assert (run / "checkpoints" / stage / "last.ckpt").is_file()
    resumed = _run(tmp_path, tmp_path / "fresh", f"ckpt_path={run}")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "resuming the run in" in resumed.stderr + resumed.stdout
    assert _metrics(run) == reference


@pytest.mark.parametrize("signum", [pytest.param("SIGINT", marks=pytest.mark.slow), "SIGTERM"])
def test_sigint_sigterm_save_last_checkpoint(tmp_path, signum):
    run = tmp_path / "run"
    proc = _run(tmp_path, run, *_signal_at("drpose", epoch=1, batch=2, signum=signum))
    assert proc.returncode != 0
    last = run / "checkpoints" / "refiner" / "last.ckpt"
    assert last.is_file(), proc.stderr[-3000:]
    state = torch.load(last, weights_only=True)
    steps_per_epoch = 6  # 4 people x 12 frames x 4 cameras x 2 (flip) / batch 64
    # Saved at the interruption, mid-epoch (SIGTERM lets the running batch finish first).
    assert steps_per_epoch + 2 <= state["global_step"] <= steps_per_epoch + 3
    assert "resume with ckpt_path" in proc.stdout + proc.stderr
