"""Evaluation under DDP (two CPU processes, gloo) gives the numbers of one process, on an odd-sized set."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

from conftest import REPO


def test_two_process_eval_matches_one(tmp_path, tiny_run):
    ckpt = tiny_run / "checkpoints" / "refiner" / "refiner.ckpt"
    results = {}
    for trainer in ("cpu", "ddp_sim"):
        run = tmp_path / trainer
        cmd = [sys.executable, str(REPO / "eval.py"), f"ckpt_path={ckpt}", f"trainer={trainer}", "sampler.H=3",
               "data.limit=37", "eval.figures=0", "trainer.enable_progress_bar=false", f"hydra.run.dir={run}"]
        proc = subprocess.run(cmd, env={**os.environ, "OMP_NUM_THREADS": "1"}, capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 0, proc.stderr[-3000:]
        results[trainer] = json.loads((run / "results.json").read_text())
    one, two = results["cpu"], results["ddp_sim"]
    assert one["n_samples"] == two["n_samples"] == 37
    for key, value in one.items():
        if isinstance(value, float) and math.isnan(value):  # smoothness of a data.limit subset: NaN in both
            assert math.isnan(two[key]), key
        elif isinstance(value, float):
            assert two[key] == pytest.approx(value, abs=1e-6), key
