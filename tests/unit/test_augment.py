"""The augmentation's pose transforms (drpose.data.augment) against invariants computed here: bone lengths,
joint angles between a bone and its parent bone, the lowest joint's height, the hip line's heading."""

from __future__ import annotations

import numpy as np
import pytest

from drpose.data import augment as T
from drpose.geometry.skeleton import BONES, PARENTS

from helpers import bone_lengths


def _poses(n: int = 32, seed: int = 0) -> np.ndarray:
    """Plausible-looking random poses (n, 17, 3) in metres: a standing template with jittered joints."""
    template = np.array([
        [0, 0, 1.0], [-0.12, 0, 1.0], [-0.12, 0.02, 0.55], [-0.12, 0, 0.1], [0.12, 0, 1.0], [0.12, 0.02, 0.55],
        [0.12, 0, 0.1], [0, 0, 1.25], [0, 0, 1.5], [0, 0.02, 1.62], [0, 0, 1.75], [0.18, 0, 1.48], [0.22, 0, 1.2],
        [0.24, 0.05, 0.95], [-0.18, 0, 1.48], [-0.22, 0, 1.2], [-0.24, 0.05, 0.95],
    ])
    rng = np.random.default_rng(seed)
    poses = template + rng.normal(0, 0.04, (n, 17, 3))
    poses[:, 0] = 0.5 * (poses[:, 1] + poses[:, 4])  # the root is the hips' midpoint, as in the CMU file
    return poses + rng.uniform(-1, 1, (n, 1, 3)) * [1.0, 1.0, 0.0]


def _joint_angles(pose: np.ndarray) -> np.ndarray:
    """Angle (n, k) between every bone and its parent bone (bones not attached to the root)."""
    out = []
    for j, p in BONES:
        if PARENTS[p] < 0:
            continue
        a, b = pose[:, p] - pose[:, PARENTS[p]], pose[:, j] - pose[:, p]
        cos = np.sum(a * b, -1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
        out.append(np.arccos(np.clip(cos, -1, 1)))
    return np.stack(out, -1)


def test_bone_lengths_scale_as_configured_and_joint_angles_stay():
    pose = _poses()
    scales = np.random.default_rng(1).uniform(0.8, 1.2, (len(pose), len(T.BONE_GROUPS)))
    out = T.scale_bones(pose, scales)
    expected = np.ones((len(pose), 17))
    for g, joints in enumerate(T.BONE_GROUPS.values()):
        expected[:, list(joints)] = scales[:, [g]]
    child = [j for j, _ in BONES]
    np.testing.assert_allclose(bone_lengths(out), bone_lengths(pose) * expected[:, child], rtol=1e-12)
    np.testing.assert_allclose(_joint_angles(out), _joint_angles(pose), atol=1e-9)
    np.testing.assert_array_equal(out[:, 0], pose[:, 0])
    left_right = [(4, 1), (5, 2), (6, 3), (11, 14), (12, 15), (13, 16)]  # left and right scaled alike
    for left, right in left_right:
        np.testing.assert_allclose(expected[:, left], expected[:, right])


def test_yaw_keeps_bone_lengths_and_lowest_joint_height():
    pose = _poses()
    angle = np.random.default_rng(2).uniform(-np.pi, np.pi, len(pose))
    out = T.rotate_about_root(pose, T.yaw_matrix(angle))
    np.testing.assert_allclose(bone_lengths(out), bone_lengths(pose), rtol=1e-12)
    np.testing.assert_allclose(out[..., 2].min(-1), pose[..., 2].min(-1), atol=1e-12)
    np.testing.assert_allclose(out[:, 0], pose[:, 0], atol=1e-12)
    # A quarter turn by hand: (x, y) relative to the root -> (-y, x).
    quarter = T.rotate_about_root(pose[:1], T.yaw_matrix(np.array([np.pi / 2])))
    rel = pose[0] - pose[0, 0]
    np.testing.assert_allclose(quarter[0] - pose[0, 0], np.stack([-rel[:, 1], rel[:, 0], rel[:, 2]], -1), atol=1e-12)


def test_tilt_is_a_rotation_about_a_horizontal_axis():
    pose = _poses()
    rng = np.random.default_rng(3)
    heading, angle = rng.uniform(0, 2 * np.pi, len(pose)), rng.uniform(-0.2, 0.2, len(pose))
    r = T.tilt_matrix(heading, angle)
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    axis = np.stack([np.cos(heading), np.sin(heading), np.zeros_like(heading)], -1)
    np.testing.assert_allclose(np.einsum("bij,bj->bi", r, axis), axis, atol=1e-12)  # the axis stays
    np.testing.assert_allclose(np.arccos(np.einsum("bij,j->bi", r, T.UP)[:, 2]), np.abs(angle), atol=1e-9)
    np.testing.assert_allclose(bone_lengths(T.rotate_about_root(pose, r)), bone_lengths(pose), rtol=1e-12)


def test_local_directions_rebuild_the_pose_exactly():
    pose = _poses()
    pelvis, local, lengths = T.local_directions(pose)
    np.testing.assert_allclose(np.linalg.norm(local[:, 1:], axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(pelvis @ np.swapaxes(pelvis, -1, -2), np.broadcast_to(np.eye(3), pelvis.shape), atol=1e-12)
    np.testing.assert_allclose(T.assemble_local(pose[:, 0], pelvis, local, lengths), pose, atol=1e-12)


def test_direction_perturbation_keeps_lengths_pelvis_and_range():
    pose = _poses(64)
    low, high = T.direction_range(pose, (1.0, 99.0))
    np.testing.assert_allclose(T.perturb_directions(pose, np.zeros(pose.shape), low, high), pose, atol=1e-12)
    noise = np.random.default_rng(4).normal(0, 0.3, pose.shape)
    out = T.perturb_directions(pose, noise, low, high)
    assert np.abs(out - pose).max() > 0.05
    np.testing.assert_allclose(bone_lengths(out), bone_lengths(pose), rtol=1e-9)
    np.testing.assert_allclose(out[:, [0, *T.PELVIS_CHILDREN]], pose[:, [0, *T.PELVIS_CHILDREN]], atol=1e-12)
    # Before renormalising, each axis was clipped into the range widened by the original; a unit vector's
    # axes after renormalising stay within that range scaled by 1 / |clipped| <= 1 / min |clipped|.
    _, moved, _ = T.local_directions(out)
    _, local, _ = T.local_directions(pose)
    joints = list(T.PERTURBED_JOINTS)
    lo, hi = np.minimum(low[joints], local[:, joints]), np.maximum(high[joints], local[:, joints])
    clipped = np.clip(local[:, joints] + noise[:, joints], lo, hi)
    np.testing.assert_allclose(moved[:, joints], clipped / np.linalg.norm(clipped, axis=-1, keepdims=True), atol=1e-9)


def test_body_halves_join_at_the_pelvis_with_the_hip_lines_aligned():
    recipient, donor = _poses(16, seed=5), _poses(16, seed=6)
    out = T.exchange_halves(recipient, donor)
    upper = [0, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16]
    np.testing.assert_array_equal(out[:, upper], recipient[:, upper])
    legs = [0, *T.LOWER_BODY]
    dist = lambda p: np.linalg.norm(p[:, legs, None] - p[:, None, legs], axis=-1)  # noqa: E731
    np.testing.assert_allclose(dist(out), dist(donor), atol=1e-12)  # the donor's legs, rigidly moved
    np.testing.assert_allclose(np.cos(T.heading(out) - T.heading(recipient)), 1.0, atol=1e-12)
    np.testing.assert_allclose(out[:, T.LOWER_BODY, 2] - out[:, :1, 2], donor[:, T.LOWER_BODY, 2] - donor[:, :1, 2],
                               atol=1e-12)  # only turned about the vertical


def test_keep_lowest_height_moves_vertically_only():
    pose, ref = _poses(8, seed=7), _poses(8, seed=8)
    out = T.keep_lowest_height(pose, ref)
    np.testing.assert_allclose(out[..., 2].min(-1), ref[..., 2].min(-1), atol=1e-12)
    np.testing.assert_allclose(out[..., :2], pose[..., :2])
    shift = out[..., 2] - pose[..., 2]
    np.testing.assert_allclose(shift, shift[:, :1].repeat(17, 1), atol=1e-12)


@pytest.mark.parametrize("bad", [{"p": 1.5}, {"bone_length": {"range": 1.0}}, {"distance": {"range": [0, 1]}},
                                 {"colour": {}}, {"yaw": {"degrees": 3}}])
def test_bad_augment_options_name_the_key(bad):
    from drpose.data.augment_rows import augment_config
    from drpose.data.validation import PoseDataError

    with pytest.raises(PoseDataError, match=f"augment.*{next(iter(bad))}"):
        augment_config(bad)
