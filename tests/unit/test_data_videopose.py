"""VideoPose3D reader and the Human3.6M DataModule on small files generated in the exact layout.

The 2D files are made by projecting the 3D with the real Human3.6M cameras, so every expected number
below is derived here (rotation matrix from the quaternion, pinhole + distortion projection, the
normalisation formula of docs/method.md#human36m-data), independently of the reader.
"""

from __future__ import annotations

import json
import math
import re
import zlib

import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from drpose.data.h36m import H36MDataModule
from drpose.data.validation import PoseDataError
from drpose.data.videopose import VideoPoseDataModule
from drpose.geometry.calibration import load_cameras, packaged_h36m_cameras
from drpose.geometry.cameras import project_to_2d
from drpose.geometry.skeleton import H36M32_KEPT, flip_pose

from conftest import compose
from helpers import read_videopose

CAMERAS = load_cameras(packaged_h36m_cameras())
CLIPS = {
    "S1": {"Directions": 12, "Directions 1": 10, "Walking": 9, "Walking 1": 11, "Eating 2": 8},
    "S9": {"Directions": 7, "Walking 1": 6},
    "S11": {"Directions": 5, "Eating": 6},
}


def rotation_matrix(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def to_camera(world, cam):
    """X_cam = R^T (X - t) (docs/method.md#human36m-data)."""
    return (world - np.asarray(cam.translation)) @ rotation_matrix(np.asarray(cam.orientation))


def world_clip(seed, n):
    """(n, 32, 3) world metres: a root walking near the capture-volume centre, joints around it."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None]
    root = np.hstack([0.3 * np.sin(0.2 * t), 0.02 * t - 0.1, np.full((n, 1), 0.9)])  # (n, 3)
    offsets = rng.uniform(-0.5, 0.5, (1, 32, 3)) + rng.normal(0, 0.01, (n, 32, 3))
    offsets[:, 0] = 0.0  # joint 0 is the root
    return root[:, None] + offsets


def pixels(world17, cam):
    """Project (n, 17, 3) world metres with the full model, in pixels."""
    xc = torch.as_tensor(to_camera(world17, cam))
    norm = project_to_2d(xc, torch.as_tensor(cam.intrinsic_vector(), dtype=torch.float64)).numpy()
    return (norm + [1.0, cam.res_h / cam.res_w]) * cam.res_w / 2  # inverse of X / w * 2 - [1, h / w]


def make_files(folder, clips=CLIPS, mm=False, extra_3d=0, name_2d="data_2d_h36m_cpn_ft_h36m_dbb.npz"):
    """Write data_3d_h36m.npz (32 joints) and a 2D file; return the world 3D {subject: {action: (n,32,3)}}."""
    folder.mkdir(parents=True, exist_ok=True)
    d3, d2 = {}, {}
    for subject, actions in clips.items():
        d3[subject], d2[subject] = {}, {}
        for action, n in actions.items():
            world = world_clip(zlib.crc32(f"{subject}/{action}".encode()), n + extra_3d)
            d3[subject][action] = (world * (1000 if mm else 1)).astype(np.float32)
            d2[subject][action] = [
                pixels(world[:n, list(H36M32_KEPT)], cam).astype(np.float32) for cam in CAMERAS[subject]
            ]
    meta = {"layout_name": "h36m", "num_joints": 17,
            "keypoints_symmetry": [[4, 5, 6, 11, 12, 13], [1, 2, 3, 14, 15, 16]]}
    np.savez(folder / "data_3d_h36m.npz", positions_3d=d3)
    np.savez(folder / name_2d, positions_2d=d2, metadata=meta)
    return d3, d2


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("h36m")
    d3, d2 = make_files(folder)
    return folder / "data_3d_h36m.npz", folder / "data_2d_h36m_cpn_ft_h36m_dbb.npz", d3, d2


def read(files, **kw):
    kw.setdefault("subjects", ["S1"])
    kw.setdefault("units_to_m", 1.0)
    return read_videopose(files[0], files[1], CAMERAS, **kw)


def test_values_match_independent_derivation(files):
    arrays = read(files, subjects=["S9"])
    # Rows: subject, clip sorted by name ("Directions", "Walking 1"), camera, frame.
    assert len(arrays) == (7 + 6) * 4
    assert arrays.pose_2d.shape == (52, 17, 2) and arrays.pose_3d.shape == (52, 17, 3)
    world = files[2]["S9"]["Walking 1"][:, list(H36M32_KEPT)].astype(np.float64)  # (6, 17, 3)
    cam = CAMERAS["S9"][2]
    rows = slice(7 * 4 + 2 * 6, 7 * 4 + 3 * 6)
    xc = to_camera(world, cam)
    np.testing.assert_allclose(arrays.root[rows], xc[:, 0], atol=1e-5)
    np.testing.assert_allclose(arrays.pose_3d[rows], xc - xc[:, :1], atol=1e-5)
    px = files[3]["S9"]["Walking 1"][2].astype(np.float64)
    w, h = cam.res_w, cam.res_h
    np.testing.assert_allclose(arrays.pose_2d[rows], px / w * 2 - [1, h / w], atol=1e-6)
    f, c = np.asarray(cam.focal_length), np.asarray(cam.center)
    want_cam = np.concatenate([f * 2 / w, c / w * 2 - [1, h / w], cam.radial, cam.tangential])
    np.testing.assert_allclose(arrays.camera[rows], np.broadcast_to(want_cam, (6, 9)), atol=1e-6)
    np.testing.assert_array_equal(arrays.resolution[rows], np.broadcast_to([w, h], (6, 2)))
    assert np.all(arrays.pose_3d[:, 0] == 0)  # root-relative
    # The 2D of every row is the projection of its 3D target (root + pose) with its camera.
    proj = project_to_2d(torch.as_tensor(arrays.pose_3d + arrays.root[:, None]), torch.as_tensor(arrays.camera))
    np.testing.assert_allclose(proj.numpy(), arrays.pose_2d, atol=1e-5)


def test_millimetres_give_the_same_rows(tmp_path, files):
    make_files(tmp_path, clips={"S9": CLIPS["S9"]}, mm=True)
    mm = read_videopose(tmp_path / "data_3d_h36m.npz", tmp_path / "data_2d_h36m_cpn_ft_h36m_dbb.npz",
                        CAMERAS, subjects=["S9"], units_to_m=1e-3)
    m = read(files, subjects=["S9"])
    np.testing.assert_allclose(mm.pose_3d, m.pose_3d, atol=1e-5)
    np.testing.assert_allclose(mm.root, m.root, atol=1e-5)


def test_action_categories_and_subjects(files):
    arrays = read(files, subjects=["S9", "S1"])
    # Sorted categories of every clip in the file: Directions, Eating, Walking.
    assert arrays.action_names == ["Directions", "Eating", "Walking"]
    assert arrays.subject_names == ["S9", "S1"]
    s9 = 4 * (7 + 6)
    np.testing.assert_array_equal(arrays.subject[:s9], 0)
    np.testing.assert_array_equal(arrays.subject[s9:], 1)
    # S1 clips sorted: Directions (12), Directions 1 (10), Eating 2 (8), Walking (9), Walking 1 (11).
    want = np.repeat([0, 0, 1, 2, 2], 4 * np.array([12, 10, 8, 9, 11]))
    np.testing.assert_array_equal(arrays.action[s9:], want)


def test_action_filter_full_name_and_category(files):
    by_category = read(files, actions=["Walking"])
    assert len(by_category) == 4 * (9 + 11)
    by_name = read(files, actions=["Walking 1"])
    assert len(by_name) == 4 * 11
    both = read(files, actions=["Walking 1", "Eating"])
    assert len(both) == 4 * (11 + 8)


def test_skip_and_camera_ids(files):
    arrays = read(files, skip=[("S1", "Walking"), ("S9", "Directions")])  # S9 not loaded: ignored
    assert len(arrays) == 4 * (12 + 10 + 8 + 11)
    picked = read(files, camera_ids=[1, "60457274"])
    assert len(picked) == 2 * 50
    want = np.stack([CAMERAS["S1"][1].intrinsic_vector(), CAMERAS["S1"][3].intrinsic_vector()])
    np.testing.assert_allclose(picked.camera[[0, 12]], want)


def test_stride_keeps_every_nth_frame(files):
    full = read(files, actions=["Directions 1"])  # 10 frames x 4 cameras
    strided = read(files, actions=["Directions 1"], stride=3)
    assert len(strided) == 4 * math.ceil(10 / 3)
    np.testing.assert_array_equal(strided.pose_3d[:4], full.pose_3d[[0, 3, 6, 9]])
    np.testing.assert_array_equal(strided.pose_2d[4:8], full.pose_2d[[10, 13, 16, 19]])


def test_frame_counts_are_truncated_to_the_shorter(tmp_path):
    world = make_files(tmp_path, clips={"S9": {"Directions": 60}}, extra_3d=2)[0]  # 3D has 62 frames
    arrays = read_videopose(tmp_path / "data_3d_h36m.npz", tmp_path / "data_2d_h36m_cpn_ft_h36m_dbb.npz",
                            CAMERAS, subjects=["S9"], units_to_m=1.0)
    assert len(arrays) == 4 * 60
    xc = to_camera(world["S9"]["Directions"][:60, list(H36M32_KEPT)].astype(np.float64), CAMERAS["S9"][0])
    np.testing.assert_allclose(arrays.root[:60], xc[:, 0], atol=1e-5)
    # The 2D side may also be the longer one (Human3.6M videos with extra frames).
    d2 = np.load(tmp_path / "data_2d_h36m_cpn_ft_h36m_dbb.npz", allow_pickle=True)["positions_2d"].item()
    d3 = {"S9": {"Directions": world["S9"]["Directions"][:58]}}
    np.savez(tmp_path / "short3d.npz", positions_3d=d3)
    arrays = read_videopose(tmp_path / "short3d.npz", tmp_path / "data_2d_h36m_cpn_ft_h36m_dbb.npz",
                            CAMERAS, subjects=["S9"], units_to_m=1.0)
    assert len(arrays) == 4 * 58
    np.testing.assert_allclose(arrays.pose_2d[:58] * 500 + [500, 501], d2["S9"]["Directions"][0][:58], atol=1e-3)


def test_large_frame_mismatch_is_an_error(tmp_path):
    make_files(tmp_path, clips={"S9": {"Walking 1": 20}}, extra_3d=5)  # 25 vs 20: 20% apart
    with pytest.raises(PoseDataError) as err:
        read_videopose(tmp_path / "data_3d_h36m.npz", tmp_path / "data_2d_h36m_cpn_ft_h36m_dbb.npz",
                       CAMERAS, subjects=["S9"], units_to_m=1.0)
    msg = str(err.value)
    for part in ("'S9'", "'Walking 1'", "25 frames", "20 in", "data_3d_h36m.npz", "data_2d_h36m_cpn"):
        assert part in msg


# ---------------------------------------------------------------- errors


def rewrite(path, key, value, **extra):
    np.savez(path, **{key: value}, **extra)
    return path


def test_missing_files(files, tmp_path):
    with pytest.raises(FileNotFoundError, match="3D pose file not found: .*nope.npz"):
        read_videopose(tmp_path / "nope.npz", files[1], CAMERAS, subjects=["S1"], units_to_m=1.0)
    with pytest.raises(FileNotFoundError, match="2D keypoint file not found: .*nope2d.npz"):
        read_videopose(files[0], tmp_path / "nope2d.npz", CAMERAS, subjects=["S1"], units_to_m=1.0)


def test_not_an_npz(files, tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"this is not a zip archive")
    with pytest.raises(PoseDataError, match=r"3D pose file .*bad.npz is not a valid .npz archive"):
        read_videopose(bad, files[1], CAMERAS, subjects=["S1"], units_to_m=1.0)


def test_missing_keys(files, tmp_path):
    p3 = rewrite(tmp_path / "k3.npz", "poses", np.zeros(3))
    with pytest.raises(PoseDataError, match=r"k3.npz has no key 'positions_3d' \(found: \['poses'\]\)"):
        read_videopose(p3, files[1], CAMERAS, subjects=["S1"], units_to_m=1.0)
    p2 = rewrite(tmp_path / "k2.npz", "keypoints", np.zeros(3))
    with pytest.raises(PoseDataError, match=r"k2.npz has no key 'positions_2d' \(found: \['keypoints'\]\)"):
        read_videopose(files[0], p2, CAMERAS, subjects=["S1"], units_to_m=1.0)


def test_unknown_subject_lists_available(files):
    with pytest.raises(PoseDataError, match=r"unknown subject \['S7'\] .*available: \['S1', 'S11', 'S9'\]"):
        read(files, subjects=["S1", "S7"])


def test_unknown_action(files):
    with pytest.raises(PoseDataError, match=r"unknown action 'Sitting'.*available categories: "
                                            r"\['Directions', 'Eating', 'Walking'\]"):
        read(files, actions=["Walking", "Sitting"])
    with pytest.raises(PoseDataError, match=r"unknown skipped action \['Posing'\].*positions_3d\['S1'\]"):
        read(files, skip=[("S1", "Posing")])


def test_wrong_joint_count(tmp_path, files):
    d3 = {"S1": {"Walking": np.zeros((9, 20, 3), np.float32)}}
    p3 = rewrite(tmp_path / "j.npz", "positions_3d", d3)
    with pytest.raises(PoseDataError, match=r"positions_3d\['S1'\]\['Walking'\]: expected shape "
                                            r"\(frames, 32 or 17, 3\), found \(9, 20, 3\)"):
        read_videopose(p3, files[1], CAMERAS, subjects=["S1"], units_to_m=1.0)
    d2 = np.load(files[1], allow_pickle=True)["positions_2d"].item()
    d2["S1"]["Walking"][2] = np.zeros((9, 16, 2), np.float32)
    p2 = rewrite(tmp_path / "j2.npz", "positions_2d", d2)
    with pytest.raises(PoseDataError, match=r"positions_2d\['S1'\]\['Walking'\]\[2\]: expected shape "
                                            r"\(frames, 17, 2\), found \(9, 16, 2\)"):
        read_videopose(files[0], p2, CAMERAS, subjects=["S1"], units_to_m=1.0)


def test_non_finite_values_name_the_clip(tmp_path, files):
    d3 = np.load(files[0], allow_pickle=True)["positions_3d"].item()
    d3["S9"]["Walking 1"] = d3["S9"]["Walking 1"].copy()
    d3["S9"]["Walking 1"][4, 3, 1] = np.nan
    d3["S9"]["Walking 1"][5, 0, 0] = np.inf
    p3 = rewrite(tmp_path / "nan.npz", "positions_3d", d3)
    with pytest.raises(PoseDataError, match=r"positions_3d\['S9'\]\['Walking 1'\]: 2 non-finite values "
                                            r"\(NaN/inf\), first at frame 4"):
        read_videopose(p3, files[1], CAMERAS, subjects=["S9"], units_to_m=1.0)


def test_wrong_number_of_cameras(tmp_path, files):
    d2 = np.load(files[1], allow_pickle=True)["positions_2d"].item()
    d2["S9"]["Directions"] = d2["S9"]["Directions"][:3]
    p2 = rewrite(tmp_path / "cams.npz", "positions_2d", d2)
    with pytest.raises(PoseDataError, match=r"positions_2d\['S9'\]\['Directions'\] has 3 camera views; "
                                            r"expected a list of 4 \(the cameras of S9"):
        read_videopose(files[0], p2, CAMERAS, subjects=["S9"], units_to_m=1.0)


def test_subject_missing_from_camera_file(tmp_path, files):
    calib = json.loads(packaged_h36m_cameras().read_text())
    del calib["extrinsics"]["S9"]
    path = tmp_path / "cams.json"
    path.write_text(json.dumps(calib))
    with pytest.raises(PoseDataError, match=r"unknown subject \['S9'\] in camera file .*cams.json; available"):
        read_videopose(files[0], files[1], path, subjects=["S1", "S9"], units_to_m=1.0)


def test_clip_missing_from_2d_file_and_wrong_layout(tmp_path, files):
    d2 = np.load(files[1], allow_pickle=True)["positions_2d"].item()
    del d2["S9"]["Walking 1"]
    p2 = rewrite(tmp_path / "miss.npz", "positions_2d", d2)
    with pytest.raises(PoseDataError, match=r"positions_2d\['S9'\] has no action 'Walking 1'"):
        read_videopose(files[0], p2, CAMERAS, subjects=["S9"], units_to_m=1.0)
    coco = {"layout_name": "coco", "keypoints_symmetry": [[1, 3, 5], [2, 4, 6]]}
    p2 = rewrite(tmp_path / "coco.npz", "positions_2d", d2, metadata=coco)
    with pytest.raises(PoseDataError, match=r"keypoints_symmetry .* expected the Human3.6M-17 layout"):
        read_videopose(files[0], p2, CAMERAS, subjects=["S9"], units_to_m=1.0)


# ---------------------------------------------------------------- DataModules


def module(folder, **kw):
    args = dict(root=folder, file_3d="data_3d_h36m.npz", file_2d="data_2d_h36m_{keypoints}.npz",
                keypoints="cpn_ft_h36m_dbb", camera_file=packaged_h36m_cameras(), units="m",
                train_subjects=["S1"], test_subjects=["S9"])
    args.update(kw)
    return VideoPoseDataModule(**args)


def test_val_clips_held_out_of_training(files):
    dm = module(files[0].parent, val_clip_every=2)
    # S1 clips by name: Directions, Directions 1, Eating 2, Walking, Walking 1 -> 2nd and 4th held out.
    assert dm.held_out_clips() == {"S1": ["Directions 1", "Walking"]}
    assert len(dm.load_split("train")) == 4 * (12 + 8 + 11)
    assert len(dm.load_split("val")) == 4 * (10 + 9)
    assert len(dm.load_split("test")) == 4 * (7 + 6)
    with pytest.raises(PoseDataError, match="no validation split: set data.val_subjects or data.val_clip_every"):
        module(files[0].parent).load_split("val")
    assert len(module(files[0].parent, val_subjects=["S11"]).load_split("val")) == 4 * (5 + 6)


def test_a_subject_in_two_splits_is_refused(files):
    for kw, pair in [(dict(val_subjects=["S1"]), "train_subjects and data.val_subjects share ['S1']"),
                     (dict(val_subjects=["S11", "S9"]), "val_subjects and data.test_subjects share ['S9']"),
                     (dict(test_subjects=["S1", "S9"]), "train_subjects and data.test_subjects share ['S1']")]:
        with pytest.raises(PoseDataError, match=re.escape(pair)):
            module(files[0].parent, **kw)


def test_flip_doubles_training_rows_and_strides(files):
    dm = module(files[0].parent, stride=2, test_stride=3)
    train = dm.dataset("train")
    n = 4 * sum(math.ceil(k / 2) for k in CLIPS["S1"].values())
    assert len(train) == 2 * n
    t = train.tensors
    torch.testing.assert_close(t["pose_2d"][n:], flip_pose(t["pose_2d"][:n]))
    torch.testing.assert_close(t["pose_3d"][n:], flip_pose(t["pose_3d"][:n]))
    assert t["flipped"][n:].all() and not t["flipped"][:n].any()
    assert len(dm.dataset("test")) == 4 * (math.ceil(7 / 3) + math.ceil(6 / 3))  # not flipped


def test_datamodule_option_errors(files):
    with pytest.raises(PoseDataError, match=r"data.units: expected one of \['m', 'mm'\], found 'cm'"):
        module(files[0].parent, units="cm")
    with pytest.raises(PoseDataError, match="skip_actions entry 'S11-Directions': expected 'Subject/Action'"):
        module(files[0].parent, skip_actions=["S11-Directions"])
    with pytest.raises(FileNotFoundError, match=r"data_2d_h36m_hrnet.npz \(data.keypoints='hrnet'\)"):
        module(files[0].parent, keypoints="hrnet").load_split("train")


def h36m_config(data_dir, **overrides):
    """``data=h36m`` as train.py composes it (with conf/data/_base.yaml), reading from ``data_dir``."""
    cfg = OmegaConf.merge(compose("train", data_dir, ["data=h36m", f"paths.data_dir={data_dir}"]), {"data": overrides})
    return instantiate(cfg.data)


def test_h36m_config_defaults_and_s11_directions(tmp_path):
    clips = {s: {"Directions": 6, "Walking 1": 5} for s in ("S1", "S5", "S6", "S7", "S8", "S9", "S11")}
    make_files(tmp_path / "h36m", clips=clips)
    make_files(tmp_path / "h36m", clips=clips, name_2d="data_2d_h36m_gt.npz")
    (tmp_path / "h36m_cameras.json").write_text(packaged_h36m_cameras().read_text())
    dm = h36m_config(tmp_path)
    assert isinstance(dm, H36MDataModule) and dm.batch_size == 512
    assert dm.path_2d.name == "data_2d_h36m_cpn_ft_h36m_dbb.npz"
    assert dm.train_subjects == ["S1", "S5", "S6", "S7", "S8"] and dm.test_subjects == ["S9", "S11"]
    test = dm.load_split("test")
    assert len(test) == 4 * (6 + 5 + 5)  # S11 "Directions" skipped, as VideoPose3D does
    assert len(h36m_config(tmp_path, skip_s11_directions=False).load_split("test")) == 4 * 2 * (6 + 5)
    gt = h36m_config(tmp_path, keypoints="gt")
    assert gt.path_2d.name == "data_2d_h36m_gt.npz"
    # Every 10th of 2 clips: no clip is held out, so training keeps all of them and val is an error.
    assert len(dm.load_split("train")) == 5 * 4 * 11
    with pytest.raises(PoseDataError, match="data.val_clip_every=10 holds out no clip"):
        dm.load_split("val")
