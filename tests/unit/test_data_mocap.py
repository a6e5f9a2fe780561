"""Mocap DataModule: units and up axis, re-centring, projection into the image, fixed detector noise."""

from __future__ import annotations

import inspect
import os
from pathlib import Path

import numpy as np
import pytest
from hydra.utils import get_class, instantiate
from omegaconf import OmegaConf

from drpose.data.datamodule import PoseDataModule
from drpose.data.detector_noise import DetectorNoiseConfig
from drpose.data.mocap import MocapDataModule, recentre_clip, to_metres_z_up
from drpose.data.pose_file import read_pose_file_without_pickle
from drpose.data.synthetic_motions import SyntheticConfig, generate_synthetic, subject_bones
from drpose.data.validation import PoseDataError
from drpose.geometry.calibration import packaged_h36m_cameras
from drpose.geometry.skeleton import BONES

from conftest import compose
from helpers import bone_lengths

REPO = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("DRPOSE_SHARED", REPO / ".." / "shared"))
SUBJECTS = ("A", "B", "C")
GEN = SyntheticConfig(frames_per_clip=200)
QUIET = {"p_outlier": 0.0, "p_limb_swap_start": 0.0}  # Gaussian AR(1) errors only


def _y_up_mm(world_z_up_m: np.ndarray) -> np.ndarray:
    """Inverse of (x, y, z) -> (x, -z, y): a z-up pose in metres written y-up in millimetres."""
    x, y, z = np.moveaxis(world_z_up_m, -1, 0)
    return np.stack([x, z, -y], axis=-1) * 1000.0


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """A y-up, millimetre mocap file: 3 people x 4 clips x 200 frames, moved off-centre, one drifting."""
    world = generate_synthetic({s: 4 for s in SUBJECTS}, GEN, seed=5)
    world["A"]["Walk 1"] = world["A"]["Walk 1"] + np.array([3.0, -2.0, 0.0], np.float32)
    drift = np.linspace(0.0, 5.0, 200)[:, None, None] * np.array([1.0, 0.0, 0.0])  # 5 m along x
    world["B"]["Jog 1"] = (world["B"]["Jog 1"] + drift).astype(np.float32)
    path = tmp_path_factory.mktemp("src") / "data_3d_mine.npz"
    np.savez(path, positions_3d={s: {a: _y_up_mm(p) for a, p in c.items()} for s, c in world.items()})
    return path, world


def _module(path: Path, cache: Path, **kw) -> MocapDataModule:
    args = dict(
        path=path, cache_dir=cache, camera_file=packaged_h36m_cameras(), units="mm", up_axis="y",
        train_subjects=["A", "B"], test_subjects=["C"], val_clip_every=4,
    )
    return MocapDataModule(**(args | kw))


def test_recentre_and_axis_conversion_hand_cases() -> None:
    # Root x goes 0 .. 4 (mean 2): centred it spans -2 .. 2, shrunk to radius 1 it spans -1 .. 1.
    clip = np.zeros((5, 17, 3))
    clip[:, 0, 0] = np.arange(5.0)
    clip[:, 1] = clip[:, 0] + [0.1, 0.2, 0.9]  # a second joint rides along
    out = recentre_clip(clip, centre=(0.5, -1.0), radius=1.0)
    np.testing.assert_allclose(out[:, 0, 0], [-0.5, 0.0, 0.5, 1.0, 1.5])
    np.testing.assert_allclose(out[:, 0, 1], -1.0)
    np.testing.assert_allclose(out[:, 1] - out[:, 0], [[0.1, 0.2, 0.9]] * 5)  # rigid, heights kept
    point = np.array([[[1.0, 2.0, 3.0]]])
    np.testing.assert_allclose(to_metres_z_up(point, "mm", "y"), [[[0.001, -0.003, 0.002]]])
    np.testing.assert_allclose(to_metres_z_up(point, "cm", "z"), [[[0.01, 0.02, 0.03]]])


def test_units_up_axis_and_recentring(source, tmp_path: Path) -> None:
    path, world = source
    dm = _module(path, tmp_path, noise="none")
    dm.files()
    # The cache folder is keyed by the settings: the same ones find it again, another radius does not.
    assert _module(path, tmp_path, noise="none").root == dm.root
    assert _module(path, tmp_path, noise="none", volume_radius=1.0).root != dm.root
    derived, meta = read_pose_file_without_pickle(dm.path_3d)
    assert meta["units"] == "m" and meta["up_axis"] == "z"
    for s in SUBJECTS:
        expected = np.array([subject_bones(s, GEN, seed=5)[c] for c, _ in BONES])  # metres
        for a, p in derived[s].items():
            measured = bone_lengths(p.astype(np.float64))  # (N, 16)
            np.testing.assert_allclose(measured, expected[None].repeat(len(p), 0), atol=2e-5)
            np.testing.assert_allclose(p[..., 2], world[s][a][..., 2], atol=2e-6)  # heights untouched
            root = p[:, 0, :2].astype(np.float64)
            np.testing.assert_allclose(root.mean(axis=0), [0.0, 0.0], atol=1e-5)
            assert np.linalg.norm(root, axis=1).max() <= 1.5 + 1e-5
    # The drifting clip spans 5 m: it was shrunk so that its farthest root sits exactly on the radius.
    np.testing.assert_allclose(np.linalg.norm(derived["B"]["Jog 1"][:, 0, :2], axis=1).max(), 1.5, atol=1e-5)
    # The same motion given z up in metres gives the same derived file.
    zm = tmp_path / "zup_m.npz"
    np.savez(zm, positions_3d=world)
    dm_m = _module(zm, tmp_path, noise="none", units="m", up_axis="z")
    dm_m.files()
    assert dm_m.root != dm.root
    again, _ = read_pose_file_without_pickle(dm_m.path_3d)
    for s in SUBJECTS:
        for a in derived[s]:
            np.testing.assert_allclose(again[s][a], derived[s][a], atol=2e-6)


def test_projected_joints_fall_inside_the_image(source, tmp_path: Path) -> None:
    dm = _module(source[0], tmp_path, noise="none")
    for split, subjects in (("train", ["A", "B"]), ("val", ["A", "B"]), ("test", ["C"])):
        arrays = dm.dataset(split).arrays
        assert arrays.subject_names == subjects
        w, h = arrays.resolution[:, :1], arrays.resolution[:, 1:]
        px = (arrays.pose_2d + np.concatenate([np.ones_like(w), h / w], axis=1)[:, None]) * w[:, None] / 2
        inside = (px[..., 0] >= 0) & (px[..., 0] < w) & (px[..., 1] >= 0) & (px[..., 1] < h)
        assert inside.mean() >= 0.99, split
    # val_clip_every 4: the 4th clip (by name) of each training subject is validation only.
    assert dm.held_out_clips() == {"A": ["Wave 1"], "B": ["Walk 1"]}
    rows_per_clip = 200 * 4
    assert len(dm.dataset("val").arrays) == 2 * rows_per_clip
    assert len(dm.dataset("train").arrays) == 2 * 3 * rows_per_clip


def test_detector_noise_is_fixed_by_its_seed_and_has_the_configured_spread(source, tmp_path: Path) -> None:
    path = source[0]
    a = _module(path, tmp_path / "a", noise="detector", noise_seed=3, noise_config=QUIET)
    b = _module(path, tmp_path / "b", noise="detector", noise_seed=3, noise_config=QUIET)
    c = _module(path, tmp_path / "c", noise="detector", noise_seed=4, noise_config=QUIET)
    for dm in (a, b, c):
        dm.files()
    da, _ = read_pose_file_without_pickle(a.path_2d)
    db, _ = read_pose_file_without_pickle(b.path_2d)
    dc, meta = read_pose_file_without_pickle(c.path_2d)
    gt, _ = read_pose_file_without_pickle(a.root / "data_2d_mocap_gt.npz")
    assert meta["noise_seed"] == 4 and meta["noise"]["p_outlier"] == 0.0
    err = []
    for s in SUBJECTS:
        for act in gt[s]:
            np.testing.assert_array_equal(np.stack(da[s][act]), np.stack(db[s][act]))
            assert np.abs(np.stack(da[s][act]) - np.stack(dc[s][act])).mean() > 1.0
            err.append((np.stack(da[s][act]) - np.stack(gt[s][act])).transpose(2, 0, 1, 3).reshape(17, -1))
    measured = np.concatenate(err, axis=1).std(axis=1)  # per joint, pixels
    # 2,400 frames x 4 cameras x 2 axes per joint, AR(1) with rho 0.8: ~2,100 effective samples.
    np.testing.assert_allclose(measured, DetectorNoiseConfig().sigma_px, rtol=0.06)
    assert a.keypoints == "detector" and a.dataset("test").arrays.pose_2d.shape == (4 * 200 * 4, 17, 2)


def test_exact_2d_matches_the_cmu_benchmark_projection(tmp_path: Path) -> None:
    cmu = SHARED / "data" / "cmu"
    if not (cmu / "data_3d_cmu.npz").is_file():
        pytest.skip(f"CMU benchmark files not found under {cmu} (set DRPOSE_SHARED)")
    d3 = np.load(cmu / "data_3d_cmu.npz", allow_pickle=True)["positions_3d"].item()
    d2 = np.load(cmu / "data_2d_cmu_gt.npz", allow_pickle=True)["positions_2d"].item()
    # The CMU clips are already centred and shrunk to 1.5 m; re-centring leaves them, and the S9
    # cameras must reproduce the benchmark's exact 2D.
    picked = {"CMU11": {"Kick 11_01": d3["CMU11"]["Kick 11_01"]}}
    picked["CMU49"] = dict(list(d3["CMU49"].items())[:1])
    src = tmp_path / "cmu_part.npz"
    np.savez(src, positions_3d=picked)
    dm = MocapDataModule(
        path=src, cache_dir=tmp_path, camera_file=packaged_h36m_cameras(), units="mm", up_axis="z",
        camera_subject="S9", noise="none", test_subjects=["CMU11", "CMU49"],
    )
    dm.files()
    ours, _ = read_pose_file_without_pickle(dm.path_2d)
    for s, clips in picked.items():
        for a in clips:
            np.testing.assert_allclose(np.stack(ours[s][a]), np.stack(d2[s][a]), atol=0.01)


def test_bad_input_has_clear_messages(source, tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    np.savez(bad, positions_3d={"A": {"Walk 1": np.zeros((30, 16, 3))}})
    message = r"bad.npz: positions_3d\['A'\]\['Walk 1'\]: expected shape \(frames, 17, 3\), found \(30, 16"
    with pytest.raises(PoseDataError, match=message):
        _module(bad, tmp_path, train_subjects=["A"], test_subjects=["B"]).files()
    with pytest.raises(PoseDataError, match=r"up_axis must be one of \['z', 'y'\], found 'x'"):
        _module(source[0], tmp_path, up_axis="x")
    with pytest.raises(PoseDataError, match=r"units must be one of \['cm', 'm', 'mm'\], found 'inch'"):
        _module(source[0], tmp_path, units="inch")
    with pytest.raises(PoseDataError, match=r"data.noise: expected one of \['none', 'detector'\], found 'cp"):
        _module(source[0], tmp_path, noise="cpn")
    with pytest.raises(PoseDataError, match=r"data.noise_config: unknown key\(s\) \['sigma'\]"):
        _module(source[0], tmp_path, noise_config={"sigma": 3.0})
    with pytest.raises(FileNotFoundError, match=r"mocap 3D file \(data.path\) not found: .*missing.npz"):
        _module(tmp_path / "missing.npz", tmp_path)
    with pytest.raises(PoseDataError, match=r"unknown camera subject \['S2'\] in camera file"):
        _module(source[0], tmp_path, camera_subject="S2").files()
    unknown = r"unknown subject \['Z'\] in .*positions_3d.*available: \['A', 'B', 'C'\]"
    with pytest.raises(PoseDataError, match=unknown):
        _module(source[0], tmp_path, test_subjects=["Z"]).dataset("test")


def test_hydra_config_names_every_argument(source, tmp_path: Path) -> None:
    cfg = compose("train", tmp_path, ["data=mocap"])  # with conf/data/_base.yaml and the noise table
    data = cfg.data
    cls = get_class(data._target_)
    assert cls is MocapDataModule
    params = set(inspect.signature(cls.__init__).parameters)
    params |= set(inspect.signature(PoseDataModule.__init__).parameters)
    assert set(data) - {"_target_"} == params - {"self", "kwargs"}
    assert OmegaConf.to_container(data.noise_config) == {
        k: list(v) if isinstance(v, tuple) else v for k, v in DetectorNoiseConfig().__dict__.items()
    }
    assert data.batch_size == 512 and data.noise == "detector"
    cfg.data.path, cfg.data.up_axis = str(source[0]), "y"
    cfg.data.train_subjects, cfg.data.test_subjects = ["A", "B"], ["C"]
    dm = instantiate(cfg.data)
    assert isinstance(dm, MocapDataModule) and dm.root.parent == Path(cfg.paths.cache_dir)
    assert len(dm.dataset("test").arrays) == 4 * 200 * 4
