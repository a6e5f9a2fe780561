"""Synthetic embedded dataset: determinism, rigid bones, joint limits, floor and volume, cameras, splits."""

from __future__ import annotations

import inspect
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra.utils import get_class, instantiate
from omegaconf import OmegaConf

from drpose.data.datamodule import PoseDataModule
from drpose.data.detector_noise import DetectorNoiseConfig
from drpose.data.pose_file import read_pose_file_without_pickle
from drpose.data.synthetic import SyntheticDataModule
from drpose.data.synthetic_motions import MOTIONS, SyntheticConfig, generate_synthetic
from drpose.data.validation import PoseDataError
from drpose.geometry.calibration import packaged_h36m_cameras
from drpose.geometry.cameras import project_to_2d
from drpose.geometry.skeleton import BONES

from conftest import compose
from helpers import bone_lengths

CLIPS = {"S1": 6, "S5": 6}


@pytest.fixture(scope="module")
def clips() -> dict[str, dict[str, np.ndarray]]:
    return generate_synthetic(CLIPS, SyntheticConfig(), seed=0)


@pytest.fixture(scope="module")
def datamodule(tmp_path_factory: pytest.TempPathFactory) -> SyntheticDataModule:
    dm = SyntheticDataModule(cache_dir=tmp_path_factory.mktemp("cache"), camera_file=packaged_h36m_cameras())
    dm.setup()
    return dm


def _all_frames(clips: dict[str, dict[str, np.ndarray]]) -> list[np.ndarray]:
    return [p.astype(np.float64) for c in clips.values() for p in c.values()]


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between row vectors (N, 3) in degrees."""
    cos = np.einsum("nc,nc->n", a, b) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def test_same_seed_same_clips_other_seed_differs(clips) -> None:
    again = generate_synthetic(CLIPS, SyntheticConfig(), seed=0)
    other = generate_synthetic(CLIPS, SyntheticConfig(), seed=1)
    assert list(again["S1"]) == ["Walk 1", "Jog 1", "Wave 1", "Squat 1", "Turn 1", "Reach 1"]
    for s in CLIPS:
        for a in clips[s]:
            np.testing.assert_array_equal(clips[s][a], again[s][a])
            assert np.abs(clips[s][a] - other[s][a]).mean() > 0.01
    # A person's clips do not depend on which other people are generated.
    alone = generate_synthetic({"S5": 1}, SyntheticConfig(), seed=0)
    np.testing.assert_array_equal(alone["S5"]["Walk 1"], clips["S5"]["Walk 1"])


def test_shapes_units_and_rigid_bones(clips) -> None:
    per_subject = []
    for subject, by_action in clips.items():
        lengths = []
        for action, p in by_action.items():
            assert p.shape == (50, 17, 3) and p.dtype == np.float32, (subject, action)
            bl = bone_lengths(p.astype(np.float64))  # (N, 16)
            assert bl.std(axis=0).max() < 1e-5, (subject, action)  # rigid within float32 precision
            lengths.append(bl.mean(axis=0))
        lengths = np.array(lengths)
        np.testing.assert_allclose(lengths, lengths[:1].repeat(len(lengths), 0), atol=1e-5)  # same person
        per_subject.append(lengths[0])
    bones = dict(zip([c for c, _ in BONES], np.array(per_subject).T))
    # Human3.6M-like (metres) and left/right symmetric.
    for right, left in ((2, 5), (3, 6), (15, 12), (16, 13), (1, 4), (14, 11)):
        np.testing.assert_allclose(bones[right], bones[left], atol=1e-5)
    assert np.all((0.36 < bones[2]) & (bones[2] < 0.55))  # thigh
    assert np.all((0.20 < bones[16]) & (bones[16] < 0.31))  # forearm
    assert not np.allclose(per_subject[0], per_subject[1])  # two different people


def test_knees_and_elbows_stay_within_limits(clips) -> None:
    for p in _all_frames(clips):
        left_axis = p[:, 4] - p[:, 1]  # RHip -> LHip, the pelvis' left direction
        for hip, knee, ankle in ((1, 2, 3), (4, 5, 6)):
            thigh, shin = p[:, knee] - p[:, hip], p[:, ankle] - p[:, knee]
            # Bending backwards turns thigh x shin towards the body's left; forwards would be negative.
            signed = np.einsum("nc,nc->n", np.cross(thigh, shin), left_axis)
            assert signed.min() > -1e-6, "a knee bends forwards"
            assert _angle_deg(thigh, shin).max() <= 150.0 + 1e-3
        for sho, elb, wri in ((11, 12, 13), (14, 15, 16)):
            upper, fore = p[:, elb] - p[:, sho], p[:, wri] - p[:, elb]
            assert _angle_deg(upper, fore).max() <= 150.0 + 1e-3
        # The head stays above the thorax, the thorax above the hip.
        assert np.all(p[:, 10, 2] > p[:, 8, 2]) and np.all(p[:, 8, 2] > p[:, 0, 2])


def test_floor_volume_and_smoothness(clips) -> None:
    cfg = SyntheticConfig()
    for name, p in ((a, p.astype(np.float64)) for c in clips.values() for a, p in c.items()):
        assert p[..., 2].min() >= 0.0  # no joint below the floor (z = 0)
        # A foot is on the floor (ankle joint 8 cm above it) except in a jog's flight phases.
        on_floor = np.mean(np.isclose(p[:, [3, 6], 2].min(axis=1), 0.08, atol=1e-3))
        assert on_floor > (0.4 if name.startswith("Jog") else 0.99), name
        assert np.linalg.norm(p[:, 0, :2] - np.asarray(cfg.volume_center), axis=1).max() <= cfg.volume_radius
        # Smooth: joint speeds and accelerations within human ranges (a jogger's foot: ~8 m/s, ~100 m/s^2).
        speed = np.linalg.norm(np.diff(p, axis=0), axis=-1) * cfg.fps  # (N-1, 17) m/s
        accel = np.linalg.norm(np.diff(p, n=2, axis=0), axis=-1) * cfg.fps**2  # (N-2, 17) m/s^2
        assert speed.max() < 10.0 and accel.max() < 200.0, name
        assert np.median(accel) < (30.0 if name.startswith("Jog") else 15.0), name
        if name.split(" ")[0] in ("Walk", "Jog"):
            # Circling the volume centre, the body leans into the curve: thorax inside of the feet.
            inward = np.asarray(cfg.volume_center) - p[:, 0, :2]
            inward /= np.linalg.norm(inward, axis=1, keepdims=True)
            lean = p[:, 8, :2] - p[:, [3, 6], :2].mean(axis=1)  # (N, 2)
            assert np.mean(np.sum(lean * inward, axis=1)) > 0.05, name


def test_split_sizes_cameras_and_motion_coverage(datamodule: SyntheticDataModule) -> None:
    # 50 frames per clip x 4 cameras: train 4 people x 8 clips (x2 with flip), val 1 x 6, test 2 x 5.
    assert len(datamodule.dataset("train")) == 2 * 4 * 8 * 50 * 4
    assert len(datamodule.dataset("val")) == 1 * 6 * 50 * 4
    assert len(datamodule.dataset("test")) == 2 * 5 * 50 * 4
    for split in ("train", "val", "test"):
        arrays = datamodule.dataset(split).arrays
        assert sorted(arrays.action_names) == sorted(MOTIONS)
        assert set(arrays.action.tolist()) == set(range(len(MOTIONS)))  # every motion in every split
        w, h = arrays.resolution[:, 0:1], arrays.resolution[:, 1:2]
        px = (arrays.pose_2d + np.concatenate([np.ones_like(w), h / w], axis=1)[:, None]) * w[:, None] / 2
        inside = (px[..., 0] >= 0) & (px[..., 0] < w) & (px[..., 1] >= 0) & (px[..., 1] < h)
        assert inside.mean() >= 0.99
        assert np.abs(arrays.pose_3d[:, 0]).max() == 0.0  # root-relative


def test_exact_2d_is_the_projection_and_detector_2d_is_noisy(datamodule: SyntheticDataModule) -> None:
    cams = packaged_h36m_cameras()
    gt = SyntheticDataModule(cache_dir=datamodule.root.parent, camera_file=cams, keypoints="gt")
    assert gt.root == datamodule.root  # one cache folder holds both 2D sources
    exact = gt.dataset("test").arrays
    x = torch.from_numpy(exact.pose_3d + exact.root[:, None]).double()
    reprojected = project_to_2d(x, torch.from_numpy(exact.camera).double()).numpy()
    np.testing.assert_allclose(reprojected, exact.pose_2d, atol=2e-5)
    detected = datamodule.dataset("test").arrays
    np.testing.assert_array_equal(detected.pose_3d, exact.pose_3d)
    err_px = np.linalg.norm(detected.pose_2d - exact.pose_2d, axis=-1) * 500  # 1000 px wide images
    assert 5.0 < err_px.mean() < 10.0


def test_cache_reused_keyed_by_config_readable_without_pickle(datamodule: SyntheticDataModule) -> None:
    stamp = datamodule.path_3d.stat().st_mtime_ns
    same = SyntheticDataModule(cache_dir=datamodule.root.parent, camera_file=packaged_h36m_cameras())
    same.files()
    assert same.root == datamodule.root and same.path_3d.stat().st_mtime_ns == stamp
    other = SyntheticDataModule(
        cache_dir=datamodule.root.parent, camera_file=packaged_h36m_cameras(),
        generator={"frames_per_clip": 20},
    )
    assert other.root != datamodule.root
    assert not list(datamodule.root.glob("*.tmp"))
    poses, meta = read_pose_file_without_pickle(datamodule.path_3d)
    pickled = np.load(datamodule.path_3d, allow_pickle=True)["positions_3d"].item()
    assert meta["units"] == "m" and sorted(poses) == sorted(pickled)
    for s in pickled:
        for a in pickled[s]:
            np.testing.assert_array_equal(poses[s][a], pickled[s][a])
    views, meta_2d = read_pose_file_without_pickle(datamodule.root / "data_2d_synthetic_detector.npz")
    assert len(views["S9"]["Walk 1"]) == 4 and views["S9"]["Walk 1"][0].shape == (50, 17, 2)
    assert meta_2d["noise"]["frame_correlation"] == 0.8


def test_bad_options_have_clear_messages(tmp_path: Path) -> None:
    cams = packaged_h36m_cameras()
    with pytest.raises(PoseDataError, match=r"unknown subject \['S2'\] in camera file .*available: \['S1',"):
        SyntheticDataModule(cache_dir=tmp_path, camera_file=cams, train_subjects=["S1", "S2"]).files()
    with pytest.raises(PoseDataError, match=r"data.val_subjects and data.test_subjects share \['S8'\]"):
        SyntheticDataModule(cache_dir=tmp_path, camera_file=cams, test_subjects=["S8"])
    with pytest.raises(PoseDataError, match=r"data.train_subjects lists \['S1'\] more than once"):
        SyntheticDataModule(cache_dir=tmp_path, camera_file=cams, train_subjects=["S1", "S5", "S1"])
    with pytest.raises(PoseDataError, match=r"data.generator: unknown key\(s\) \['frames'\]"):
        SyntheticDataModule(cache_dir=tmp_path, camera_file=cams, generator={"frames": 10})
    with pytest.raises(PoseDataError, match=r"data.keypoints: expected 'gt' or 'detector', found 'cpn'"):
        SyntheticDataModule(cache_dir=tmp_path, camera_file=cams, keypoints="cpn")
    with pytest.raises(FileNotFoundError, match=r"camera file \(data.camera_file\) not found: .*nope.json"):
        SyntheticDataModule(cache_dir=tmp_path, camera_file=tmp_path / "nope.json")
    with pytest.raises(ValueError, match=r"motions: unknown \['Dance'\]"):
        SyntheticConfig(motions=("Walk", "Dance"))


def test_hydra_config_names_every_argument_and_the_defaults(tmp_path: Path) -> None:
    cfg = compose("train", tmp_path, ["data=synthetic", "seed=7"])  # with conf/data/_base.yaml and the noise table
    data = cfg.data
    cls = get_class(data._target_)
    assert cls is SyntheticDataModule
    params = set(inspect.signature(cls.__init__).parameters)
    params |= set(inspect.signature(PoseDataModule.__init__).parameters)
    params -= {"self", "kwargs"}
    assert set(data) - {"_target_"} == params
    assert OmegaConf.to_container(data.generator) == _lists(asdict(SyntheticConfig()))
    assert OmegaConf.to_container(data.noise_config) == _lists(asdict(DetectorNoiseConfig()))
    assert data.batch_size == 512
    dm = instantiate(cfg.data)
    assert isinstance(dm, SyntheticDataModule) and dm.root.parent == Path(cfg.paths.cache_dir)
    assert dm.seed == 7 and dm.motion_seed == 0  # shuffling follows the run's seed, the motion stays


def _lists(d: dict) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
