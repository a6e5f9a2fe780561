"""eval.py on a folder that holds only the test subjects: only the evaluated split's subjects are required."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from drpose.data.cmu import CMUDataModule
from drpose.data.validation import PoseDataError

from conftest import compose

REPO = Path(__file__).resolve().parents[2]
CMU = Path(os.environ.get("DRPOSE_SHARED", REPO.parent / "shared")) / "data" / "cmu"
FRAMES = 30  # frames kept of each clip

pytestmark = pytest.mark.skipif(not (CMU / "data_3d_cmu.npz").is_file(),
                                reason=f"CMU benchmark files not found in {CMU} (set DRPOSE_SHARED)")


def make_test_only_folder(tmp_path: Path, subjects=("CMU01", "CMU11")) -> Path:
    """The public CMU layout (3D, detector 2D, cameras) cut to ``subjects`` and FRAMES frames per clip."""
    out = tmp_path / "cmu_test_only"
    out.mkdir()
    d3 = np.load(CMU / "data_3d_cmu.npz", allow_pickle=True)
    d2 = np.load(CMU / "data_2d_cmu_detector.npz", allow_pickle=True)
    p3, p2 = d3["positions_3d"].item(), d2["positions_2d"].item()
    np.savez(out / "data_3d_cmu.npz", positions_3d={s: {a: v[:FRAMES] for a, v in p3[s].items()} for s in subjects},
             metadata=d3["metadata"])
    np.savez(out / "data_2d_cmu_detector.npz", metadata=d2["metadata"],
             positions_2d={s: {a: [view[:FRAMES] for view in v] for a, v in p2[s].items()} for s in subjects})
    cams = json.loads((CMU / "cameras.json").read_text())
    cams["extrinsics"] = {s: cams["extrinsics"][s] for s in subjects}
    (out / "cameras.json").write_text(json.dumps(cams))
    return out


def clips(subject: str) -> int:
    return len(np.load(CMU / "data_3d_cmu.npz", allow_pickle=True)["positions_3d"].item()[subject])


def test_test_split_needs_only_the_test_subjects(tmp_path):
    root = make_test_only_folder(tmp_path)
    dm = CMUDataModule(root, test_subjects=["CMU01", "CMU11"])  # default training subjects: absent from root
    rows = dm.load_split("test")
    assert len(rows) == 4 * FRAMES * (clips("CMU01") + clips("CMU11"))  # 4 cameras per frame
    with pytest.raises(PoseDataError, match="unknown subjects? .*CMU35"):
        dm.load_split("train")  # training still needs its subjects, and says which one is missing


def test_eval_on_a_test_only_folder(tmp_path, tiny_refiner_ckpt):
    from drpose.cli.eval import evaluate

    root = make_test_only_folder(tmp_path)
    cfg = compose("eval", tmp_path / "e", [f"ckpt_path={tiny_refiner_ckpt}", "data=cmu", f"data.root={root}",
                                           "data.test_subjects=[CMU01,CMU11]", "sampler.H=2", "eval.figures=0"])
    results = evaluate(cfg)
    assert results["data"]["test_subjects"] == ["CMU01", "CMU11"]
    assert np.isfinite(results["initial/mpjpe"]) and results["initial/mpjpe"] > 0
