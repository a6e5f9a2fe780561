"""Geometry the tests use to check the library against (not needed by the library itself)."""

from __future__ import annotations

import numpy as np
import torch

from drpose.geometry.cameras import _qrot
from drpose.geometry.skeleton import BONES


def camera_to_world(x: np.ndarray, orientation, translation) -> np.ndarray:
    """Inverse of :func:`drpose.geometry.cameras.world_to_camera`: ``X = q * X_cam + t``."""
    q = np.broadcast_to(np.asarray(orientation, dtype=x.dtype), x.shape[:-1] + (4,))
    return _qrot(q, x) + np.asarray(translation, dtype=x.dtype)


def bone_lengths(pose: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """Length of each of the 16 bones: (..., 17, 3) -> (..., 16)."""
    child = [c for c, _ in BONES]
    parent = [p for _, p in BONES]
    diff = pose[..., child, :] - pose[..., parent, :]
    if isinstance(diff, torch.Tensor):
        return torch.linalg.norm(diff, dim=-1)
    return np.linalg.norm(diff, axis=-1)
