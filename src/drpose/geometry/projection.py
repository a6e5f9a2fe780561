"""World points to pixels through calibrated cameras, and the metadata of a 2D file of such projections."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from drpose.geometry.cameras import Camera, image_coordinates, project_to_2d, world_to_camera
from drpose.geometry.skeleton import LEFT, NUM_JOINTS, RIGHT


def metadata_2d() -> dict:
    """``metadata`` of a VideoPose3D 2D file in the 17-joint layout (a fresh dict)."""
    return {"layout_name": "h36m", "num_joints": NUM_JOINTS, "keypoints_symmetry": [list(LEFT), list(RIGHT)]}


def project_to_pixels(world: np.ndarray, cameras: Sequence[Camera]) -> np.ndarray:
    """World points (N, J, 3) in metres -> pixels (cams, N, J, 2), full Human3.6M camera model."""
    views = []
    for cam in cameras:
        xyz = world_to_camera(np.asarray(world, dtype=np.float64), cam.orientation, cam.translation)  # (N, J, 3)
        intrinsics = torch.from_numpy(cam.intrinsic_vector().astype(np.float64))
        norm = project_to_2d(torch.from_numpy(xyz), intrinsics)  # (N, J, 2) normalised
        views.append(image_coordinates(norm.numpy(), cam.res_w, cam.res_h))
    return np.stack(views).astype(np.float32)
