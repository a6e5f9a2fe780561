"""Joint rotations fitted to bone directions, and their Euler angles continuous over time (docs/animation.md).

Twist rule: a bone's direction fixes its joint's rotation up to a turn about the bone. Where three joints fix
a frame of the body, that frame sets it: the pelvis (Hip) from the hips (x: right hip -> left hip) and the
spine (y), the chest (Spine, and Thorax with it) from the spine (y: Spine -> Thorax) and the shoulders (x).
Every other joint takes, in its parent's frame, the rotation nearest to its previous frame's that points
the bone (the previous rotation followed by the smallest turn from its old direction to the new one); the
first frame starts from the rest pose. The minimal rotation from the rest pose instead flips the twist by
half a turn when a bone passes through the opposite of its rest direction.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from drpose.animation.hierarchy import EULER_ORDER, JOINTS, REST_DIRECTIONS
from drpose.geometry.skeleton import PARENTS

PELVIS, CHEST = "Hip", "Spine"  # the joints whose global rotation is a body frame; Thorax follows Spine


def smallest_turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) the rotation by the smallest angle taking unit vector ``a`` to unit vector ``b`` (Rodrigues);
    for opposite vectors a half turn about an axis perpendicular to ``a``."""
    axis = np.cross(a, b)
    sin, cos = np.linalg.norm(axis), float(np.dot(a, b))
    if sin < 1e-12:
        if cos > 0:
            return np.eye(3)
        helper = np.eye(3)[np.argmin(np.abs(a))]
        axis = np.cross(a, helper)
        return Rotation.from_rotvec(np.pi * axis / np.linalg.norm(axis)).as_matrix()
    return Rotation.from_rotvec(axis / sin * np.arctan2(sin, cos)).as_matrix()


def body_frame(x_hint: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(3, 3) rotation with columns (x, y, z): y the unit direction given, x the hint made perpendicular to it."""
    y = y / np.linalg.norm(y)
    x = x_hint - np.dot(x_hint, y) * y
    x = x / np.linalg.norm(x)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def fit_rotations(points: np.ndarray) -> np.ndarray:
    """Local rotations (F, len(JOINTS), 3, 3) whose forward kinematics points every bone along ``points``'
    (F, 17, 3) bones (Human3.6M order; a world frame Y up; frames already free of degenerate bones)."""
    frames = len(points)
    local = np.broadcast_to(np.eye(3), (frames, len(JOINTS), 3, 3)).copy()
    glob = np.empty_like(local)
    previous = np.broadcast_to(np.eye(3), (len(JOINTS), 3, 3)).copy()  # the last frame's local rotations
    for t in range(frames):
        p = points[t]  # (17, 3)
        for i, joint in enumerate(JOINTS):
            parent = glob[t, joint.parent] if joint.parent >= 0 else np.eye(3)
            if joint.name == PELVIS:
                g = body_frame(p[4] - p[1], p[7] - p[0])
            elif joint.name == CHEST:
                g = body_frame(p[11] - p[14], p[8] - p[7])
            elif joint.aims is None:  # Thorax and the joints with end sites: no bone of their own to point
                g = parent
            else:
                child = joint.aims
                bone = p[child] - p[PARENTS[child]]
                target = parent.T @ (bone / np.linalg.norm(bone))  # the bone in the parent's frame
                rest_now = previous[i] @ REST_DIRECTIONS[child]
                g = parent @ smallest_turn(rest_now, target) @ previous[i]
            glob[t, i] = g
            local[t, i] = parent.T @ g
        previous = local[t]
    return local


def continuous_euler(local: np.ndarray) -> np.ndarray:
    """Euler angles (F, J, 3) in degrees of (F, J, 3, 3) rotations, order :data:`EULER_ORDER`, continuous over
    time: of the two angle triples of a rotation, (a, b, c) and (a + 180, 180 - b, c + 180), each frame takes
    the one nearest the previous frame's, each angle shifted by whole turns to lie within 180 of it."""
    frames, joints = local.shape[:2]
    with warnings.catch_warnings():  # at the gimbal pose scipy sets the third angle to 0: still the same rotation
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        first = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_euler(EULER_ORDER, degrees=True)
    first = first.reshape(frames, joints, 3)
    second = first + np.array([180.0, 0.0, 180.0])
    second[..., 1] = 180.0 - first[..., 1]
    out = np.empty_like(first)
    out[0] = first[0]
    for t in range(1, frames):
        best = None
        for candidate in (first[t], second[t]):
            shifted = candidate - 360.0 * np.round((candidate - out[t - 1]) / 360.0)  # (J, 3)
            if best is None:
                best, best_gap = shifted, np.abs(shifted - out[t - 1]).sum(-1)
            else:
                gap = np.abs(shifted - out[t - 1]).sum(-1)  # (J,)
                best = np.where((gap < best_gap)[:, None], shifted, best)
        out[t] = best
    return out
