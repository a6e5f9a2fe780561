"""The camera model and skeleton helpers (drpose.geometry.cameras / skeleton) against hand-derived numbers."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from drpose.geometry.calibration import load_cameras, packaged_h36m_cameras
from drpose.geometry.cameras import (
    flip_camera,
    image_coordinates,
    normalize_screen_coordinates,
    project_to_2d,
    world_to_camera,
)
from drpose.geometry.skeleton import flip_pose

from helpers import bone_lengths, camera_to_world


@pytest.fixture(scope="module")
def cameras():
    return load_cameras(packaged_h36m_cameras())


def rotation_matrix(q):
    """Camera-to-world rotation of a unit quaternion (w, x, y, z), the textbook formula."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def random_pose(rng, n=5, depth=5.0):
    """(n, 17, 3) camera-frame poses about ``depth`` metres in front of the camera."""
    root = np.array([0.2, -0.3, depth]) + rng.normal(0, 0.1, (n, 1, 3))
    return root + rng.uniform(-0.6, 0.6, (n, 17, 3))


def test_normalisation_hand_computed():
    # w = 1000, h = 1002: X / w * 2 - [1, h / w]
    px = np.array([[250.0, 501.0], [1000.0, 1002.0], [0.0, 0.0]])
    want = np.array([[-0.5, 0.0], [1.0, 1.002], [-1.0, -1.002]])
    np.testing.assert_allclose(normalize_screen_coordinates(px, 1000, 1002), want, atol=1e-12)
    np.testing.assert_allclose(image_coordinates(want, 1000, 1002), px, atol=1e-9)


def test_intrinsic_vector_hand_computed(cameras):
    # S1 camera 0: f = (1145.0494, 1143.7811), c = (512.5415, 515.4515) px, 1000 x 1002;
    # expected f * 2 / w and c / w * 2 - [1, h / w].
    cam = cameras["S1"][0]
    vec = cam.intrinsic_vector()
    assert vec.shape == (9,)
    np.testing.assert_allclose(vec[:2], [2.2900988, 2.2875623], atol=1e-6)
    np.testing.assert_allclose(vec[2:4], [0.0250830, 0.0289030], atol=1e-6)
    np.testing.assert_allclose(vec[4:7], [-0.20709892, 0.24777518, -0.00307515], atol=1e-7)
    np.testing.assert_allclose(vec[7:], [-0.00097570, -0.00142447], atol=1e-7)


def test_zero_distortion_projection_is_pinhole():
    cam = torch.tensor([2.3, 2.2, 0.05, -0.04, 0, 0, 0, 0, 0], dtype=torch.float64)
    x = torch.tensor([[0.3, -0.2, 4.0], [-1.0, 0.5, 2.5]], dtype=torch.float64)
    want = torch.tensor([[2.3 * 0.075 + 0.05, 2.2 * -0.05 - 0.04], [2.3 * -0.4 + 0.05, 2.2 * 0.2 - 0.04]],
                        dtype=torch.float64)
    torch.testing.assert_close(project_to_2d(x, cam), want)


def test_distortion_hand_computed():
    # x/z = (0.1, 0.2): r2 = 0.05; radial = 1 + 0.1 * 0.05 = 1.005; tan = p1 x + p2 y = 0.01 * 0.1 = 0.001
    # distorted = xx (1.005 + 0.001) + p r2 = (0.1006 + 0.0005, 0.2012) -> f * d + c
    cam = torch.tensor([2.0, 2.0, 0.1, 0.0, 0.1, 0, 0, 0.01, 0], dtype=torch.float64)
    x = torch.tensor([[0.4, 0.8, 4.0]], dtype=torch.float64)
    want = torch.tensor([[2.0 * 0.1011 + 0.1, 2.0 * 0.2012]], dtype=torch.float64)
    torch.testing.assert_close(project_to_2d(x, cam), want)


def test_projection_clamps_ratios():
    cam = torch.tensor([1.0, 1.0, 0, 0, 0, 0, 0, 0, 0], dtype=torch.float64)
    x = torch.tensor([[3.0, -5.0, 1.0]], dtype=torch.float64)  # x/z = 3, y/z = -5 -> clamped to 1, -1
    torch.testing.assert_close(project_to_2d(x, cam), torch.tensor([[1.0, -1.0]], dtype=torch.float64))


def test_world_camera_round_trip_and_rotation_matrix(cameras):
    rng = np.random.default_rng(0)
    world = rng.uniform(-2, 2, (4, 17, 3))
    for cam in cameras["S9"]:
        xc = world_to_camera(world, cam.orientation, cam.translation)
        # X_cam = R^T (X - t) with R the camera-to-world rotation (docs/method.md#human36m-data); the
        # file's quaternions are unit to ~2e-8, which the two formulas treat differently by < 1 micrometre.
        r = rotation_matrix(np.asarray(cam.orientation))
        np.testing.assert_allclose(xc, (world - np.asarray(cam.translation)) @ r, atol=1e-6)
        np.testing.assert_allclose(camera_to_world(xc, cam.orientation, cam.translation), world, atol=1e-6)
    # An exactly unit quaternion: the round trip is exact to rounding.
    q = np.array([0.5, -0.5, 0.5, -0.5])
    xc = world_to_camera(world, q, (1.0, -2.0, 0.5))
    np.testing.assert_allclose(xc, (world - [1.0, -2.0, 0.5]) @ rotation_matrix(q), atol=1e-12)
    np.testing.assert_allclose(camera_to_world(xc, q, (1.0, -2.0, 0.5)), world, atol=1e-12)


def test_bone_lengths_unchanged_by_camera_transform(cameras):
    rng = np.random.default_rng(1)
    world = rng.uniform(-1, 1, (6, 17, 3))
    cam = cameras["S11"][2]
    xc = world_to_camera(world, cam.orientation, cam.translation)
    np.testing.assert_allclose(bone_lengths(xc), bone_lengths(world), atol=1e-9)


def test_flip_twice_is_identity(cameras):
    rng = np.random.default_rng(2)
    pose = rng.normal(size=(3, 17, 3))
    np.testing.assert_array_equal(flip_pose(flip_pose(pose)), pose)
    pose_t = torch.as_tensor(pose)
    torch.testing.assert_close(flip_pose(flip_pose(pose_t)), pose_t)
    cam = cameras["S1"][1].intrinsic_vector()
    np.testing.assert_array_equal(flip_camera(flip_camera(cam)), cam)
    flipped = flip_camera(cam)
    np.testing.assert_array_equal(flipped[[2, 7]], -cam[[2, 7]])  # c_x and p1 negated
    np.testing.assert_array_equal(np.delete(flipped, [2, 7]), np.delete(cam, [2, 7]))


def test_flipped_pose_and_camera_project_to_flipped_2d(cameras):
    rng = np.random.default_rng(3)
    pose = torch.as_tensor(random_pose(rng))  # (5, 17, 3) absolute, camera frame
    for cam in cameras["S5"]:
        vec = torch.as_tensor(cam.intrinsic_vector(), dtype=torch.float64)  # full distortion
        proj = project_to_2d(pose, vec)
        proj_of_flipped = project_to_2d(flip_pose(pose), flip_camera(vec))
        torch.testing.assert_close(proj_of_flipped, flip_pose(proj))
