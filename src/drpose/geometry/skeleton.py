"""The Human3.6M 17-joint skeleton and left/right flipping (docs/method.md#human36m-data)."""

from __future__ import annotations

import numpy as np
import torch

NUM_JOINTS = 17
JOINT_NAMES = (
    "Hip", "RHip", "RKnee", "RFoot", "LHip", "LKnee", "LFoot", "Spine", "Thorax",
    "Neck/Nose", "Head", "LShoulder", "LElbow", "LWrist", "RShoulder", "RElbow", "RWrist",
)
PARENTS = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 9, 8, 11, 12, 8, 14, 15)
LEFT = (4, 5, 6, 11, 12, 13)
RIGHT = (1, 2, 3, 14, 15, 16)
# The 16 bones (child, parent).
BONES = tuple((j, p) for j, p in enumerate(PARENTS) if p >= 0)
# Joints removed from the 32-joint Human3.6M skeleton to get the 17 used here.
H36M32_REMOVED = (4, 5, 9, 10, 11, 16, 20, 21, 22, 23, 24, 28, 29, 30, 31)
H36M32_KEPT = tuple(j for j in range(32) if j not in H36M32_REMOVED)


def _flip_permutation() -> list[int]:
    perm = list(range(NUM_JOINTS))
    for a, b in zip(LEFT, RIGHT):
        perm[a], perm[b] = b, a
    return perm


FLIP_PERM = tuple(_flip_permutation())


def flip_pose(pose: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """Mirror a pose (..., 17, C): negate x and swap left/right joints. Its own inverse."""
    out = pose[..., list(FLIP_PERM), :]
    out = out.clone() if isinstance(out, torch.Tensor) else out.copy()
    out[..., 0] = -out[..., 0]
    return out
