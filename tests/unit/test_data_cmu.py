"""The CMU benchmark files in the shared data folder, read through CMUDataModule (data/cmu/README.md)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra.utils import instantiate

import drpose.cli.hydra_config  # noqa: F401  (registers the resolvers the configs use)
from drpose.data.cmu import CMUDataModule
from drpose.geometry.cameras import project_to_2d

from conftest import compose

REPO = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("DRPOSE_SHARED", REPO.parent / "shared"))
CMU = SHARED / "data" / "cmu"

pytestmark = pytest.mark.skipif(
    not (CMU / "data_3d_cmu.npz").is_file(),
    reason=f"CMU benchmark files not found in {CMU} (set DRPOSE_SHARED to the shared folder)",
)

# Frames per subject, from the README's table.
FRAMES = {"CMU35": 4654, "CMU49": 1232, "CMU01": 1146, "CMU11": 249, "CMU02-cc": 5336,
          "CMU05-cc": 4127, "CMU06-cc": 3598, "CMU01-cc": 2061}


@pytest.fixture(scope="module")
def gt_module():
    return CMUDataModule(CMU, keypoints="gt")


def pixels(norm, resolution):
    """Normalised (N, J, 2) back to pixels with each row's (w, h): (X + [1, h / w]) * w / 2."""
    w = resolution[:, 0, None].astype(np.float64)  # (N, 1)
    h = resolution[:, 1, None].astype(np.float64)
    x = norm.astype(np.float64)
    return np.stack([(x[..., 0] + 1) * w / 2, (x[..., 1] + h / w) * w / 2], axis=-1)


def reprojected_pixels(arrays):
    """Project each row's 3D target (root + pose) with its camera vector, in pixels."""
    absolute = torch.as_tensor(arrays.pose_3d, dtype=torch.float64) + torch.as_tensor(arrays.root)[:, None]
    norm = project_to_2d(absolute, torch.as_tensor(arrays.camera, dtype=torch.float64)).numpy()
    return pixels(norm, arrays.resolution)


def test_recipe_validates_on_a_held_out_person(tmp_path):
    """experiment=cmu: CMU49 whole is the validation split and no frame of it is trained on; the other four
    training subjects are trained on in full (every 4th frame); frame counts from the README and the file."""
    cfg = compose("train", tmp_path, ["experiment=cmu", f"paths.shared_dir={SHARED}"])
    dm = instantiate(cfg.data)
    assert list(dm.val_subjects) == ["CMU49"] and "CMU49" not in dm.train_subjects
    assert len(dm.load_split("val")) == 4 * FRAMES["CMU49"]
    d3 = np.load(CMU / "data_3d_cmu.npz", allow_pickle=True)["positions_3d"].item()
    trained = ("CMU35", "CMU02-cc", "CMU05-cc", "CMU06-cc")
    # Every 4th frame of every clip of the four, seen by the four cameras.
    assert len(dm.load_split("train")) == 4 * sum(-(-len(clip) // 4) for s in trained for clip in d3[s].values())


def test_test_split_reprojects_onto_the_gt_2d_file(gt_module):
    test = gt_module.load_split("test")
    assert len(test) == 4 * (FRAMES["CMU01"] + FRAMES["CMU11"] + FRAMES["CMU01-cc"])  # 13,824 rows
    gt = np.load(CMU / "data_2d_cmu_gt.npz", allow_pickle=True)["positions_2d"].item()
    # Row order: subject as listed, clip by name, camera, frame.
    want = np.concatenate([view for s in ("CMU01", "CMU11", "CMU01-cc") for a in sorted(gt[s]) for view in gt[s][a]])
    assert np.abs(reprojected_pixels(test) - want).max() < 0.01
    # The normalised 2D of the reader is the same file: X / w * 2 - [1, h / w] per camera.
    np.testing.assert_allclose(pixels(test.pose_2d, test.resolution), want, atol=1e-3)


def test_targets_are_root_relative_metres(gt_module):
    test = gt_module.load_split("test")
    assert np.all(test.pose_3d[:, 0] == 0)
    cc = test.subject == test.subject_names.index("CMU01-cc")
    # The -cc subjects share one body: thigh 477 mm, shin 498 mm (README); bones are rigid.
    thigh = np.linalg.norm(test.pose_3d[cc, 2] - test.pose_3d[cc, 1], axis=-1)  # RHip-RKnee
    shin = np.linalg.norm(test.pose_3d[cc, 3] - test.pose_3d[cc, 2], axis=-1)  # RKnee-RFoot
    np.testing.assert_allclose(thigh, 0.477, atol=1.5e-3)
    np.testing.assert_allclose(shin, 0.498, atol=1.5e-3)
    depth = test.root[:, 2]
    assert 2.0 < depth.min() and depth.max() < 9.0  # metres in front of the Human3.6M cameras


def test_train_and_validation_clips(gt_module):
    held = gt_module.held_out_clips()
    assert held == {
        "CMU35": ["Run 35_22", "Walk 35_02", "Walk 35_08", "Walk 35_14", "Walk 35_31"], "CMU49": [],
        "CMU02-cc": ["Swordplay 02_08"], "CMU05-cc": ["Dance 05_11"], "CMU06-cc": ["Dribble 06_07", "Dribble 06_14"],
    }
    train, val = gt_module.load_split("train"), gt_module.load_split("val")
    total = 4 * sum(FRAMES[s] for s in ("CMU35", "CMU49", "CMU02-cc", "CMU05-cc", "CMU06-cc"))
    assert len(train) + len(val) == total  # 75,788 rows
    assert 0.09 < len(val) / total < 0.13
    assert set(train.action_names[i] for i in np.unique(train.action)) >= {
        "Walk", "Run", "Balance", "Bend", "Jump", "Punch", "Swordplay", "Wash", "Dance", "Dribble"}
    # Categories are indexed the same way in every split.
    assert train.action_names == val.action_names == gt_module.load_split("test").action_names


def test_config_reads_the_detector_2d(tmp_path):
    cfg = compose("train", tmp_path, ["data=cmu", f"paths.data_dir={SHARED / 'data'}"])
    dm = instantiate(cfg.data)
    assert isinstance(dm, CMUDataModule) and dm.batch_size == 512 and dm.units == "mm"
    assert dm.path_2d == CMU / "data_2d_cmu_detector.npz"
    test = dm.load_split("test")
    error = np.linalg.norm(reprojected_pixels(test) - pixels(test.pose_2d, test.resolution), axis=-1)
    assert 6.5 < error.mean() < 9.0  # README: detector-like errors, mean 7.7 px

