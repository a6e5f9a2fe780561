"""Human3.6M camera model: the camera vector, normalised/image coordinates, world -> camera, projection.

Camera vector layout used everywhere in drpose (9 values, normalised image units):
``[fx, fy, cx, cy, k1, k2, k3, p1, p2]`` with ``f = f_px * 2 / w`` and ``c`` normalised like 2D joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

CAMERA_VECTOR_SIZE = 9


@dataclass(frozen=True)
class Camera:
    """One calibrated camera: intrinsics in pixels, extrinsics camera-to-world (translation in metres)."""

    id: str
    center: tuple[float, float]
    focal_length: tuple[float, float]
    radial: tuple[float, float, float]
    tangential: tuple[float, float]
    res_w: int
    res_h: int
    orientation: tuple[float, float, float, float]  # quaternion (w, x, y, z), camera-to-world
    translation: tuple[float, float, float]  # camera centre in world coordinates, metres

    def intrinsic_vector(self) -> np.ndarray:
        """The 9-value camera vector in normalised image units."""
        f = np.asarray(self.focal_length, dtype=np.float64) / self.res_w * 2.0
        c = normalize_screen_coordinates(np.asarray(self.center, dtype=np.float64), self.res_w, self.res_h)
        return np.concatenate([f, c, self.radial, self.tangential]).astype(np.float32)


def normalize_screen_coordinates(x: np.ndarray, w: float, h: float) -> np.ndarray:
    """Pixels to normalised image units: ``X / w * 2 - [1, h / w]`` (docs/method.md#human36m-data)."""
    assert x.shape[-1] == 2
    return x / w * 2.0 - np.array([1.0, h / w], dtype=x.dtype)


def image_coordinates(x: np.ndarray, w: float, h: float) -> np.ndarray:
    """Inverse of :func:`normalize_screen_coordinates`."""
    assert x.shape[-1] == 2
    return (x + np.array([1.0, h / w], dtype=x.dtype)) * w / 2.0


def _qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4) in (w, x, y, z) order."""
    qvec = q[..., 1:]
    uv = np.cross(qvec, v)
    uuv = np.cross(qvec, uv)
    return v + 2.0 * (q[..., :1] * uv + uuv)


def _qinverse(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def world_to_camera(x: np.ndarray, orientation, translation) -> np.ndarray:
    """``X_cam = q^-1 * (X - t)`` for points (..., 3); q camera-to-world, t the camera centre."""
    q = np.broadcast_to(np.asarray(orientation, dtype=x.dtype), x.shape[:-1] + (4,))
    return _qrot(_qinverse(q), x - np.asarray(translation, dtype=x.dtype))


def project_to_2d(x: torch.Tensor, camera: torch.Tensor) -> torch.Tensor:
    """Full Human3.6M projection with radial and tangential distortion (docs/method.md#human36m-data).

    x: (..., J, 3) camera-frame points (absolute, not root-relative); camera: (..., 9) broadcastable
    to x's leading dims. Returns (..., J, 2) in normalised image units. x/z and y/z are clamped to [-1, 1].
    """
    cam = camera.unsqueeze(-2)  # (..., 1, 9)
    f, c, k, p = cam[..., 0:2], cam[..., 2:4], cam[..., 4:7], cam[..., 7:9]
    xx = torch.clamp(x[..., :2] / x[..., 2:3], min=-1.0, max=1.0)
    r2 = torch.sum(xx**2, dim=-1, keepdim=True)
    radial = 1.0 + torch.sum(k * torch.cat([r2, r2**2, r2**3], dim=-1), dim=-1, keepdim=True)
    tan = torch.sum(p * xx, dim=-1, keepdim=True)
    xxx = xx * (radial + tan) + p * r2
    return f * xxx + c


def flip_camera(camera: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """Camera vector of the mirrored image: negate c_x and p1."""
    out = camera.clone() if isinstance(camera, torch.Tensor) else camera.copy()
    out[..., 2] = -out[..., 2]
    out[..., 7] = -out[..., 7]
    return out
