"""MPI-INF-3DHP test-set reader on generated ``data_test_3dhp.npz`` files (docs/method.md#mpi-inf-3dhp-data)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from drpose.data.mpi3dhp import (
    MPI3DHP_TO_H36M,
    OUTDOOR_CAMERA,
    STUDIO_CAMERA,
    MPIINF3DHPDataModule,
    read_3dhp_test,
)
from drpose.data.validation import PoseDataError
from drpose.geometry.cameras import project_to_2d
from drpose.geometry.skeleton import JOINT_NAMES, LEFT, RIGHT
from drpose.protocols import MPI3DHP_JOINTS

from conftest import compose

# Pixels per mm and principal points, by hand: TS1-4 2048 px / 10 mm = 204.8; TS5-6 1920 / 10 = 1080 / 5.625 = 192.
PINHOLE = {
    "studio": dict(f=7.32506 * 204.8, c=(1024 - 0.0322884 * 204.8, 1024 + 0.0929296 * 204.8), w=2048, h=2048),
    "outdoor": dict(f=8.770747185 * 192, c=(960 - 0.104908645 * 192, 540 + 0.104899704 * 192), w=1920, h=1080),
}


def sequence(seed, n, camera, valid):
    """One TS entry in 3DHP joint order: 3D mm in the camera frame, 2D by the pinhole in pixels."""
    rng = np.random.default_rng(seed)
    p3 = np.array([100.0, -200.0, 4000.0]) + rng.uniform(-600, 600, (n, 17, 3))  # (n, 17, 3) mm
    k = PINHOLE[camera]
    p2 = k["f"] * p3[..., :2] / p3[..., 2:] + np.asarray(k["c"])  # (n, 17, 2) px
    p3[~valid] = np.nan  # invalid frames hold garbage in the release
    return {"valid": valid.astype(np.float64), "data_3d": p3.astype(np.float32), "data_2d": p2.astype(np.float32)}


@pytest.fixture(scope="module")
def test_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("3dhp")
    valid = np.array([1, 0, 1, 1, 0, 1], dtype=bool)
    data = {
        "TS1": sequence(1, 6, "studio", valid),
        "TS3": sequence(3, 4, "studio", np.ones(4, bool)),
        "TS5": sequence(5, 5, "outdoor", np.array([0, 1, 1, 0, 1], bool)),
    }
    np.savez(folder / "data_test_3dhp.npz", data=data)
    return folder / "data_test_3dhp.npz", data


def test_joint_map_by_name():
    assert len(MPI3DHP_TO_H36M) == 17 and sorted(MPI3DHP_TO_H36M) == list(range(17))
    pairs = {
        "Hip": "pelvis", "RHip": "r_hip", "RKnee": "r_knee", "RFoot": "r_ankle", "LHip": "l_hip",
        "LKnee": "l_knee", "LFoot": "l_ankle", "Spine": "spine", "Thorax": "neck", "Neck/Nose": "head",
        "Head": "head_top", "LShoulder": "l_shoulder", "LElbow": "l_elbow", "LWrist": "l_wrist",
        "RShoulder": "r_shoulder", "RElbow": "r_elbow", "RWrist": "r_wrist",
    }
    for i, name in enumerate(JOINT_NAMES):
        assert MPI3DHP_JOINTS[MPI3DHP_TO_H36M[i]] == pairs[name]
    assert MPI3DHP_TO_H36M[0] == 14 and MPI3DHP_TO_H36M[10] == 0
    # Symmetry: the 3DHP left joints land on Human3.6M LEFT, the right ones on RIGHT.
    side = {MPI3DHP_JOINTS[j][:2] for j in (MPI3DHP_TO_H36M[i] for i in LEFT)}
    assert side == {"l_"}
    assert {MPI3DHP_JOINTS[MPI3DHP_TO_H36M[i]][:2] for i in RIGHT} == {"r_"}


def test_valid_frames_mapping_units_and_scenes(test_file):
    path, data = test_file
    arrays = read_3dhp_test(path, ["TS1", "TS3", "TS5"])
    assert len(arrays) == 4 + 4 + 3  # valid frames only
    assert arrays.scene_names == ["GS", "noGS", "Outdoor"]
    np.testing.assert_array_equal(arrays.scene, [0] * 4 + [1] * 4 + [2] * 3)
    assert arrays.action_names == ["TS1", "TS3", "TS5"]
    np.testing.assert_array_equal(arrays.action, [0] * 4 + [1] * 4 + [2] * 3)
    np.testing.assert_array_equal(arrays.subject, arrays.action)
    # TS1 valid frames 0, 2, 3, 5: H36M Hip = pelvis (14), Head = head_top (0), LWrist = l_wrist (7).
    raw = data["TS1"]["data_3d"][[0, 2, 3, 5]].astype(np.float64) / 1000  # (4, 17, 3) metres
    np.testing.assert_allclose(arrays.root[:4], raw[:, 14], atol=1e-6)
    np.testing.assert_allclose(arrays.pose_3d[:4, 10], raw[:, 0] - raw[:, 14], atol=1e-6)
    np.testing.assert_allclose(arrays.pose_3d[:4, 13], raw[:, 7] - raw[:, 14], atol=1e-6)
    assert np.all(arrays.pose_3d[:, 0] == 0)
    # 2D normalised with the sequence's resolution: X / w * 2 - [1, h / w].
    px = data["TS5"]["data_2d"][[1, 2, 4]][:, 0].astype(np.float64)  # head_top -> H36M Head (10)
    np.testing.assert_allclose(arrays.pose_2d[8:, 10], px / 1920 * 2 - [1, 1080 / 1920], atol=1e-6)
    np.testing.assert_array_equal(arrays.resolution, [[2048, 2048]] * 8 + [[1920, 1080]] * 3)


def test_camera_vectors_hand_computed(test_file):
    arrays = read_3dhp_test(test_file[0], ["TS1", "TS5"])
    # f = 2 f_mm / sensor_w, c = 2 c_mm / sensor_w (pixels per mm equal in x and y), no distortion.
    studio = [2 * 7.32506 / 10, 2 * 7.32506 / 10, 2 * -0.0322884 / 10, 2 * 0.0929296 / 10, 0, 0, 0, 0, 0]
    outdoor = [2 * 8.770747185 / 10] * 2 + [2 * -0.104908645 / 10, 2 * 0.104899704 / 10, 0, 0, 0, 0, 0]
    np.testing.assert_allclose(arrays.camera[0], studio, atol=1e-6)
    np.testing.assert_allclose(arrays.camera[-1], outdoor, atol=1e-6)
    # The constants are docs/method.md's values before rounding.
    assert round(STUDIO_CAMERA.focal_mm, 5) == 7.32506 and round(OUTDOOR_CAMERA.focal_mm, 4) == 8.7707
    assert np.round(STUDIO_CAMERA.center_mm, 4).tolist() == [-0.0323, 0.0929]
    assert np.round(OUTDOOR_CAMERA.center_mm, 4).tolist() == [-0.1049, 0.1049]


def test_targets_project_onto_the_2d(test_file):
    arrays = read_3dhp_test(test_file[0], ["TS1", "TS3", "TS5"])
    absolute = torch.as_tensor(arrays.pose_3d + arrays.root[:, None], dtype=torch.float64)
    proj = project_to_2d(absolute, torch.as_tensor(arrays.camera, dtype=torch.float64))
    np.testing.assert_allclose(proj.numpy(), arrays.pose_2d, atol=1e-5)


def test_datamodule_and_config(test_file):
    cfg = OmegaConf.merge(compose("train", test_file[0].parent, ["data=3dhp"]),
                          {"data": {"root": str(test_file[0].parent), "test_subjects": ["TS1", "TS5"],
                                    "test_stride": 2}})
    dm = instantiate(cfg.data)
    assert isinstance(dm, MPIINF3DHPDataModule) and dm.batch_size == 512
    assert len(dm.dataset("test")) == 2 + 2  # valid frames 0, 2, 3, 5 -> 0, 3; TS5 1, 2, 4 -> 1, 4
    with pytest.raises(PoseDataError, match="MPI-INF-3DHP provides only the test split here"):
        dm.load_split("train")


def test_errors_name_file_and_key(tmp_path, test_file):
    with pytest.raises(FileNotFoundError, match="3DHP test file not found"):
        read_3dhp_test(tmp_path / "missing.npz")
    np.savez(tmp_path / "nokey.npz", positions_3d={})
    with pytest.raises(PoseDataError, match=r"nokey.npz has no key 'data' \(found: \['positions_3d'\]\)"):
        read_3dhp_test(tmp_path / "nokey.npz")
    with pytest.raises(PoseDataError, match=r"unknown sequences \['TS2', 'TS4'\].*available: \['TS1', 'TS3', 'TS5'\]"):
        read_3dhp_test(test_file[0], ["TS1", "TS2", "TS4"])
    data = dict(test_file[1])
    data["TS3"] = {"valid": np.ones(4), "data_3d": np.zeros((4, 17, 3))}
    np.savez(tmp_path / "keys.npz", data=data)
    with pytest.raises(PoseDataError, match=r"data\['TS3'\]: missing key\(s\) \['data_2d'\]"):
        read_3dhp_test(tmp_path / "keys.npz", ["TS3"])
    data["TS3"] = {"valid": np.ones(4), "data_3d": np.zeros((4, 16, 3)), "data_2d": np.zeros((4, 17, 2))}
    np.savez(tmp_path / "joints.npz", data=data)
    with pytest.raises(PoseDataError, match=r"data\['TS3'\]\['data_3d'\] \(valid frames\): expected shape "
                                            r"\(frames, 17, 3\), found \(4, 16, 3\)"):
        read_3dhp_test(tmp_path / "joints.npz", ["TS3"])
    data["TS3"] = {"valid": np.ones(4), "data_3d": np.zeros((5, 17, 3)), "data_2d": np.zeros((4, 17, 2))}
    np.savez(tmp_path / "frames.npz", data=data)
    with pytest.raises(PoseDataError, match=r"\['data_3d'\]: shape \(5, 17, 3\) does not match the 4 frames"):
        read_3dhp_test(tmp_path / "frames.npz", ["TS3"])
    bad = dict(test_file[1]["TS1"])
    bad["data_2d"] = bad["data_2d"].copy()
    bad["data_2d"][2, 5, 0] = np.nan  # a valid frame
    np.savez(tmp_path / "nan.npz", data={"TS1": bad})
    with pytest.raises(PoseDataError, match=r"data\['TS1'\]\['data_2d'\] \(valid frames\): 1 non-finite "
                                            r".*first at frame 2"):
        read_3dhp_test(tmp_path / "nan.npz", ["TS1"])
