"""One person's 2D keypoints in memory (pixels, Human3.6M-17 order), the user's camera, and the conversion
to the model's input units (:func:`normalize_for_model`)."""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drpose.geometry.cameras import CAMERA_VECTOR_SIZE, normalize_screen_coordinates
from drpose.geometry.skeleton import NUM_JOINTS


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the user's camera, in pixels."""

    focal_length: tuple[float, float]
    center: tuple[float, float]

    def camera_vector(self, width: int, height: int) -> np.ndarray:
        """The 9-value drpose camera vector (``drpose.geometry.cameras``) with no lens distortion."""
        f = np.asarray(self.focal_length, dtype=np.float64) / width * 2.0  # f * 2 / w, as drpose.geometry.cameras.Camera
        c = normalize_screen_coordinates(np.asarray(self.center, dtype=np.float64), width, height)
        out = np.zeros(CAMERA_VECTOR_SIZE, dtype=np.float32)
        out[0:2], out[2:4] = f, c
        return out


@dataclass
class Keypoints2D:
    """A sequence of one person's 2D keypoints in H36M-17 order, pixels.

    ``conf`` 0 marks a joint the file did not give (its ``xy`` is then 0, never NaN).
    """

    xy: np.ndarray  # (N, 17, 2) pixels
    conf: np.ndarray  # (N, 17)
    width: int
    height: int
    intrinsics: Intrinsics | None = None
    frame_ids: list[Any] = field(default_factory=list)
    source_layout: str = "h36m17"

    def __len__(self) -> int:
        return len(self.xy)


def normalize_for_model(kp_px: np.ndarray, width: float, height: float) -> np.ndarray:
    """Pixels (..., 17, 2) to the model's normalised image units, float32 (drpose.geometry.cameras)."""
    kp_px = np.asarray(kp_px, dtype=np.float64)
    if kp_px.ndim < 2 or kp_px.shape[-2:] != (NUM_JOINTS, 2):
        raise ValueError(f"normalize_for_model: expected shape (..., 17, 2), found {kp_px.shape}")
    for name, value in (("width", width), ("height", height)):
        if not (isinstance(value, numbers.Real) and np.isfinite(value) and value > 0):
            raise ValueError(f"normalize_for_model: {name} must be a positive number, found {value!r}")
    return normalize_screen_coordinates(kp_px, float(width), float(height)).astype(np.float32)
