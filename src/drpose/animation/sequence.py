"""One skeleton per sequence (median bone lengths), the BVH world frame, and the frames held (docs/animation.md).

World frame of the BVH: right-handed, Y up, in centimetres, derived from the camera frame of
``prediction.npz`` (x right, y down, z forward, millimetres) by a half turn about x: (x, y, z) -> (x, -y, -z)
/ 10. Up is the camera's image up (not gravity: a tilted camera tilts the world), +Z points from the scene
towards the camera, so a person facing the camera faces +Z.
"""

from __future__ import annotations

import numpy as np

from drpose.errors import UserError
from drpose.geometry.skeleton import BONES, NUM_JOINTS, PARENTS

CM_PER_MM = 0.1
# A bone or a body frame's axes shorter than this (centimetres) fix no direction: the frame is held.
DEGENERATE_CM = 1e-4


def camera_to_world(x_mm: np.ndarray) -> np.ndarray:
    """Camera-frame millimetres (..., 3) -> the BVH world frame, centimetres: (x, -y, -z) / 10."""
    return np.stack([x_mm[..., 0], -x_mm[..., 1], -x_mm[..., 2]], axis=-1) * CM_PER_MM


def usable(points: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(F,) frames with a person, finite joints, bones of nonzero length and both body frames (the hip axis
    across the spine, the shoulder axis across the upper spine) well defined."""
    finite = np.isfinite(points).all(axis=(1, 2))
    p = np.where(finite[:, None, None], points, 0.0)  # (F, 17, 3)
    bones = np.linalg.norm(p[:, [c for c, _ in BONES]] - p[:, [q for _, q in BONES]], axis=-1)  # (F, 16)
    hips = np.linalg.norm(np.cross(p[:, 4] - p[:, 1], p[:, 7] - p[:, 0]), axis=-1)
    chest = np.linalg.norm(np.cross(p[:, 11] - p[:, 14], p[:, 8] - p[:, 7]), axis=-1)
    return (valid & finite & (bones > DEGENERATE_CM).all(axis=1) & (hips > DEGENERATE_CM ** 2)
            & (chest > DEGENERATE_CM ** 2))


def held_source(ok: np.ndarray, path: str) -> np.ndarray:
    """(F,) for every frame the usable frame it shows: itself, else the last usable one before it, else
    (at the start) the first usable one. No usable frame at all is a UserError."""
    if not ok.any():
        raise UserError(f"{path}: none of its {len(ok)} frames has a usable pose (valid, finite, no zero-length "
                        f"bone); no BVH written")
    index = np.where(ok, np.arange(len(ok)), -1)
    last = np.maximum.accumulate(index)
    return np.where(last < 0, np.flatnonzero(ok)[0], last)


def bone_lengths(points: np.ndarray) -> np.ndarray:
    """(17,) the median length of each bone over the frames (entry j: the bone from j's parent to j)."""
    out = np.zeros(NUM_JOINTS)
    for child, parent in BONES:
        out[child] = np.median(np.linalg.norm(points[:, child] - points[:, parent], axis=-1))
    return out


def rescale_bones(points: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """(F, 17, 3) the pose with its root kept and each bone's direction kept, its length set to ``lengths``."""
    out = points.copy()
    for child in range(1, NUM_JOINTS):  # parents come first
        parent = PARENTS[child]
        bone = points[:, child] - points[:, parent]
        out[:, child] = out[:, parent] + lengths[child] * bone / np.linalg.norm(bone, axis=-1, keepdims=True)
    return out
