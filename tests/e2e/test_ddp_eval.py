"""Evaluation under DDP (two CPU processes, gloo) gives the numbers of one process, on an odd-sized set."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from conftest import REPO


def test_two_process_eval_matches_one(tmp_path, tiny_run):
    ckpt = tiny_run / "checkpoints" / "refiner" / "refiner.ckpt"

    def run(trainer: str) -> dict:
        folder = tmp_path / trainer
        cmd = [sys.executable, str(REPO / "eval.py"), f"ckpt_path={ckpt}", f"trainer={trainer}", "sampler.H=3",
               "data.limit=37", "eval.figures=0", "trainer.enable_progress_bar=false", f"hydra.run.dir={folder}"]
        proc = subprocess.run(cmd, env={**os.environ, "OMP_NUM_THREADS": "1"}, capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return json.loads((folder / "results.json").read_text())

    with ThreadPoolExecutor(max_workers=2) as pool:  # side by side: each spends most of its time importing
        results = dict(zip(("cpu", "ddp_sim"), pool.map(run, ("cpu", "ddp_sim"))))
    one, two = results["cpu"], results["ddp_sim"]
    assert one["n_samples"] == two["n_samples"] == 37
    for key, value in one.items():
        if isinstance(value, float) and math.isnan(value):  # smoothness of a data.limit subset: NaN in both
            assert math.isnan(two[key]), key
        elif isinstance(value, float):
            # Each process batches its own rows: the float32 per-pose work (P-MPJPE's SVD) may round differently,
            # ~1e-8 of the value; anything from the DDP gathering itself (lost, doubled or padded rows) is far larger.
            assert two[key] == pytest.approx(value, rel=1e-7, abs=1e-6), key
