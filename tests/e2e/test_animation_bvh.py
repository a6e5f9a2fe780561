"""The BVH export (docs/animation.md) against facts derived by hand: known rotations recovered, the file's
forward kinematics (drpose.prepare.bvh, an independent reader) equal to the input with its bones at their
median lengths, no twist flip through a bone's opposite-of-rest direction, continuous Euler angles, and
bad prediction files refused with one UserError."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from drpose.animation.checks import bone_angles_deg, file_joints
from drpose.animation.cli import main as bvh_main
from drpose.animation.export import (
    animate,
    held_path,
    prediction_to_bvh,
    write_animation,
)
from drpose.animation.hierarchy import (
    EULER_ORDER,
    H36M_BVH_NAMES,
    JOINT_INDEX,
    JOINTS,
    REST_DIRECTIONS,
)
from drpose.animation.rotations import continuous_euler
from drpose.errors import UserError
from drpose.geometry.skeleton import BONES, NUM_JOINTS, PARENTS
from drpose.prepare.bvh import read_bvh

LENGTHS = np.array([0, 13, 45, 44, 13, 45, 44, 23, 25, 11, 12, 15, 28, 25, 15, 28, 25], dtype=float)  # cm


def rest_pose(root=(0.0, 90.0, 0.0)) -> np.ndarray:
    """(17, 3) the documented rest pose: each bone along its rest direction at LENGTHS."""
    p = np.zeros((NUM_JOINTS, 3))
    p[0] = root
    for j in range(1, NUM_JOINTS):
        p[j] = p[PARENTS[j]] + LENGTHS[j] * REST_DIRECTIONS[j]
    return p


def world_clip(frames=60, seed=0) -> np.ndarray:
    """(F, 17, 3) cm: a synthetic Turn/Reach-like motion in the BVH world (Y up), bone lengths jittered."""
    from drpose.data.synthetic_motions import generate_synthetic

    clip = generate_synthetic({"S1": 6})["S1"]["Reach 1"][:frames].astype(float) * 100.0  # z up, cm
    world = np.stack([clip[..., 0], clip[..., 2], -clip[..., 1]], axis=-1)
    rng = np.random.default_rng(seed)
    return world + rng.normal(0.0, 0.4, world.shape)  # bones no longer rigid


def test_hierarchy_names_and_helpers():
    names = [j.name for j in JOINTS]
    assert set(H36M_BVH_NAMES) <= set(names) and len(names) == 17 + 6
    for helper in ("RHipJoint", "LHipJoint", "LowerBack", "LowerNeck", "LClavicle", "RClavicle"):
        assert JOINTS[JOINTS[JOINT_INDEX[helper]].parent].name in ("Hip", "Thorax")


def test_a_turned_body_is_the_root_rotation_alone():
    turn = Rotation.from_euler("YZX", [130.0, 20.0, -35.0], degrees=True).as_matrix()
    pose = rest_pose() @ turn.T  # every joint rotated about the origin
    anim = animate(pose[None], np.array([True]), "test")
    assert np.allclose(anim.local[0, 0], turn, atol=1e-9)
    assert np.allclose(anim.local[0, 1:], np.eye(3), atol=1e-9)
    assert np.allclose(anim.euler[0, 0], [130.0, 20.0, -35.0], atol=1e-6)


def test_an_elbow_bent_forward_is_minus_90_degrees_about_x():
    pose = rest_pose()
    pose[13] = pose[12] + LENGTHS[13] * np.array([0.0, 0.0, 1.0])  # left forearm points forward (+Z)
    anim = animate(pose[None], np.array([True]), "test")
    assert np.allclose(anim.local[0, JOINT_INDEX["LElbow"]], Rotation.from_euler("x", -90, degrees=True).as_matrix(),
                       atol=1e-9)
    assert np.allclose(np.delete(anim.local[0], JOINT_INDEX["LElbow"], axis=0), np.eye(3), atol=1e-9)


def test_file_forward_kinematics_is_the_input_with_median_bones(tmp_path):
    points = world_clip()
    anim = animate(points, np.ones(len(points), bool), "test")
    bvh = write_animation(anim, tmp_path / "clip.bvh", 50.0)
    fk = file_joints(bvh)  # (F, 17, 3) by the BVH reader of drpose.prepare
    child, parent = [c for c, _ in BONES], [p for _, p in BONES]
    medians = np.median(np.linalg.norm(points[:, child] - points[:, parent], axis=-1), axis=0)  # (16,)
    assert np.abs(np.linalg.norm(fk[:, child] - fk[:, parent], axis=-1) - medians).max() < 1e-4
    assert bone_angles_deg(fk, points).max() < 1e-3
    assert np.abs(fk[:, 0] - points[:, 0]).max() < 1e-5


def test_the_file_format(tmp_path):
    points = world_clip(frames=5)
    bvh = write_animation(animate(points, np.ones(5, bool), "test"), tmp_path / "c.bvh", 30.0)
    motion = read_bvh(bvh)
    joints = [n for n in motion.nodes if not n.end_site]
    assert [n.name for n in joints] == [j.name for j in JOINTS] and motion.fps == 30.0
    assert np.all(joints[0].offset == 0) and joints[0].channels[:3] == ("Xposition", "Yposition", "Zposition")
    assert all(not any("position" in c for c in n.channels) for n in joints[1:])
    assert {n.channels[-3:] for n in joints} == {tuple(f"{a}rotation" for a in EULER_ORDER)}
    assert sum(n.end_site for n in motion.nodes) == 5  # the feet, the head, the wrists
    row = bvh.read_text().splitlines()[-1].split()
    assert all(len(v.split(".")[1]) >= 5 for v in row)


def test_no_twist_flip_when_a_forearm_circles_near_the_opposite_of_rest():
    frames, tilt = 73, np.radians(10.0)
    theta = np.linspace(0.0, 2 * np.pi, frames)  # a cone 10 degrees around +Y, the opposite of rest (-Y)
    forearm = np.stack([np.sin(tilt) * np.cos(theta), np.full(frames, np.cos(tilt)), np.sin(tilt) * np.sin(theta)], -1)
    poses = np.repeat(rest_pose()[None], frames, axis=0)
    poses[:, 13] = poses[:, 12] + LENGTHS[13] * forearm
    anim = animate(poses, np.ones(frames, bool), "test")
    elbow = anim.local[:, JOINT_INDEX["LElbow"]]  # (F, 3, 3)
    steps = Rotation.from_matrix(elbow[1:] @ np.swapaxes(elbow[:-1], 1, 2)).magnitude()
    swing = np.arccos(np.clip((forearm[1:] * forearm[:-1]).sum(-1), -1, 1))  # 0.87 degrees a frame
    assert np.allclose(steps, swing, atol=1e-9)  # each frame turns by the swing alone, no twist
    assert np.abs(np.diff(anim.euler, axis=0)).max() < 10.0


def test_euler_angles_unwrap_over_whole_turns_and_through_the_gimbal_pose():
    yaw = np.linspace(0.0, 720.0, 145)
    spin = Rotation.from_euler("Y", yaw[:, None], degrees=True).as_matrix()[:, None]
    assert np.allclose(continuous_euler(spin)[:, 0, 0], yaw, atol=1e-6)
    tilt = np.linspace(0.0, 180.0, 91)  # the middle angle passes 90 degrees
    roll = Rotation.from_euler("Z", tilt[:, None], degrees=True).as_matrix()[:, None]
    euler = continuous_euler(roll)[:, 0]
    assert np.abs(np.diff(euler, axis=0)).max() < 2.0 + 1e-6
    assert np.allclose(Rotation.from_euler(EULER_ORDER, euler, degrees=True).as_matrix(), roll[:, 0], atol=1e-9)


def write_prediction(path, poses_mm, valid=None, fps=50.0, drop=()):
    n = len(poses_mm)
    arrays = {"pose_3d": (poses_mm - poses_mm[:, :1]).astype(np.float32), "root": poses_mm[:, 0].astype(np.float32),
              "valid": np.ones(n, bool) if valid is None else valid, "fps": np.float64(fps)}
    np.savez(path, **{k: v for k, v in arrays.items() if k not in drop})
    return path


def camera_mm(world_cm):
    return np.stack([world_cm[..., 0], -world_cm[..., 1], -world_cm[..., 2]], axis=-1) * 10.0


def test_frames_without_a_person_or_with_nan_hold_the_last_pose(tmp_path):
    points = world_clip(frames=12)
    poses = camera_mm(points)
    poses[4, 6] = np.nan
    valid = np.ones(12, bool)
    valid[[0, 7, 8]] = False
    bvh = prediction_to_bvh(write_prediction(tmp_path / "p.npz", poses, valid))
    held = np.loadtxt(held_path(bvh), dtype=int)
    assert held.tolist() == [1, 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 0]
    fk = file_joints(bvh)
    for frame, shown in ((0, 1), (4, 3), (7, 6), (8, 6)):
        assert np.abs(fk[frame] - fk[shown]).max() < 1e-5
    assert bone_angles_deg(fk[[5]], points[[5]]).max() < 1e-3


@pytest.mark.parametrize("case, message", [
    ("no_pose", "no 'pose_3d' array"), ("bad_shape", "'pose_3d' has shape"), ("all_nan", "none of its 3 frames"),
    ("no_valid", "no 'valid' array"), ("not_npz", "not a readable .npz"), ("no_fps", "give one with --fps"),
])
def test_bad_prediction_files_are_refused(tmp_path, case, message):
    poses = camera_mm(world_clip(frames=3))
    path = tmp_path / "p.npz"
    if case == "no_pose":
        write_prediction(path, poses, drop=("pose_3d",))
    elif case == "bad_shape":
        np.savez(path, pose_3d=np.zeros((3, 16, 3), np.float32), root=np.zeros((3, 3), np.float32), valid=np.ones(3, bool))
    elif case == "all_nan":
        write_prediction(path, poses * np.nan)
    elif case == "no_valid":
        write_prediction(path, poses, drop=("valid",))
    elif case == "not_npz":
        path.write_text("not a zip")
    else:
        write_prediction(path, poses, fps=np.nan)
    with pytest.raises(UserError, match=message):
        prediction_to_bvh(path)
    assert not path.with_suffix(".bvh").exists()


def test_the_command_line(tmp_path, capsys):
    path = write_prediction(tmp_path / "p.npz", camera_mm(world_clip(frames=4)), fps=np.nan)
    with pytest.raises(SystemExit) as exit_info:
        bvh_main([str(path)])
    assert exit_info.value.code == 2 and capsys.readouterr().err.count("error:") == 1
    assert bvh_main([str(path), "--fps", "24", "--output", str(tmp_path / "out.bvh")]) == 0
    assert read_bvh(tmp_path / "out.bvh").fps == 24.0 and (tmp_path / "out_held.txt").is_file()


def test_predict_with_bvh_true_writes_the_animation_beside_the_npz(tmp_path, tiny_refiner_ckpt):
    from test_predict import keypoint_file

    from drpose.cli.predict import predict, write_outputs

    from conftest import compose

    path, _, _ = keypoint_file(tmp_path)  # 7 frames, frame 3 without a person
    cfg = compose("predict", tmp_path, [f"input={path}", f"ckpt_path={tiny_refiner_ckpt}", "sampler.H=2",
                                        "sampler.K=2", "progress=false", "figure=false", "bvh=true", "fps=12"])
    out, _ = predict(cfg)
    npz = write_outputs(out, cfg, tmp_path)
    motion = read_bvh(npz.with_suffix(".bvh"))
    assert len(motion) == 7 and motion.fps == 12.0  # a keypoint file has no frame rate: the config's
    assert np.loadtxt(held_path(npz.with_suffix(".bvh")), dtype=int).tolist() == [0, 0, 0, 1, 0, 0, 0]
