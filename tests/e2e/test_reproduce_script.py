"""scripts/reproduce_cmu.sh end to end on a few hundred CMU rows (make test-slow, ~2 min): the recipe and a
compared refiner on its frozen predictor, each at H=1 and H=10, listed in the manifest and labelled in the
tables by the models their results.json store."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from conftest import REPO, compose

pytestmark = pytest.mark.slow

TINY_CMU = "data.limit=256 stages.predictor.max_epochs=1 stages.refiner.max_epochs=1 calibration.limit=64 eval.figures=0"


def test_recipe_and_compared_refiner(cmu_dir, tmp_path):
    recipe = compose("train", tmp_path / "cfg", ["experiment=cmu"]).refiner.name
    other = "sgct_prm" if recipe == "sgct" else "sgct"
    env = {**os.environ, "PY": sys.executable, "SEEDS": "1", "PROTOCOLS": "detector", "TABLE5": "", "STOP": "0",
           "H10": "1", "COMPARE": other, "RESULTS": str(tmp_path / "res"), "RUNS": str(tmp_path / "runs"),
           "CKPTS": str(tmp_path / "ckpts"), "TRAIN_ARGS": TINY_CMU + " threads=1", "EVAL_ARGS": "data.limit=256",
           "OMP_NUM_THREADS": "1"}
    subprocess.run(["bash", "scripts/reproduce_cmu.sh"], cwd=REPO, env=env, check=True, capture_output=True)
    res = tmp_path / "res"
    listed = {ln for ln in (res / "manifest.txt").read_text().splitlines() if ln and not ln.startswith("#")}
    assert {"cmu_detector_s1_h1k1.json", "cmu_detector_s1_h10k1.json", f"cmu_detector_s1_{other}.json",
            f"cmu_detector_s1_{other}_h10k1.json", f"cmu_detector_s1_{other}_val.csv"} <= listed
    for name, refiner in (("h1k1", recipe), ("h10k1", recipe), (other, other), (f"{other}_h10k1", other)):
        stored = json.loads((res / f"cmu_detector_s1_{name}.json").read_text())
        assert stored["models"] == {"predictor": "dcgct", "refiner": refiner}, name
    # one frozen predictor under both refiners
    a, b = (json.loads((res / f"cmu_detector_s1_{n}.json").read_text()) for n in ("h1k1", other))
    assert a["initial/mpjpe"] == b["initial/mpjpe"]
    assert (tmp_path / "ckpts" / "detector" / "refiner.ckpt").is_file()
    tables = (res / "tables.md").read_text()
    label = {"sgct": "DC-GCT + SGCT", "sgct_prm": "DC-GCT + SGCT + PRM (DRPose)"}
    assert f"the recipe (`cmu_detector_s<seed>_h1k1.json`): {label[recipe]}\n" in tables
    assert f"| {label[other]} | {b['j_agg/mpjpe']:.1f} (" in tables
    assert f"{label[other]} at H=10, K=1, 256 test poses, seeds 1:" in tables
