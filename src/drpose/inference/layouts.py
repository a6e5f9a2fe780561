"""Keypoint layouts: the COCO-17 joint names and the conversion of COCO-17 keypoints to Human3.6M-17
(BlazePose-33, MediaPipe's layout, is converted through COCO-17: :mod:`drpose.inference.blazepose`).

The derivation of each Human3.6M joint and its known biases are explained in ``docs/keypoints.md``.
"""

from __future__ import annotations

import numpy as np

from drpose.geometry.skeleton import NUM_JOINTS

COCO17_NAMES = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
)
LAYOUTS = ("coco17", "h36m17", "blazepose33")
# Layout names accepted inside files (VideoPose3D metadata says "coco" / "h36m").
LAYOUT_ALIASES = {"coco17": "coco17", "coco": "coco17", "h36m17": "h36m17", "h36m": "h36m17",
                  "blazepose33": "blazepose33", "blazepose": "blazepose33"}
# Joints per keypoint of each layout.
LAYOUT_JOINTS = {"coco17": 17, "h36m17": 17, "blazepose33": 33}
# Head = eye midpoint + HEAD_EXTRAPOLATION * (eye midpoint - Thorax): Human3.6M's Head joint is the top of
# the head, ~236 mm above Thorax, while the eyes are ~156 mm above it (docs/keypoints.md): 236/156 - 1 ~ 0.5.
HEAD_EXTRAPOLATION = 0.5
_COCO = {name: i for i, name in enumerate(COCO17_NAMES)}


def _coco_derivation() -> dict[int, dict[str, float]]:
    """Each H36M-17 joint as an affine combination of COCO-17 joints (weights sum to 1)."""
    hips = {"left_hip": 0.5, "right_hip": 0.5}
    shoulders = {"left_shoulder": 0.5, "right_shoulder": 0.5}
    a = HEAD_EXTRAPOLATION
    return {
        0: hips,  # Hip: midpoint of the COCO hips
        1: {"right_hip": 1.0}, 2: {"right_knee": 1.0}, 3: {"right_ankle": 1.0},
        4: {"left_hip": 1.0}, 5: {"left_knee": 1.0}, 6: {"left_ankle": 1.0},
        7: {k: v / 2 for k, v in (hips | shoulders).items()},  # Spine: midpoint of Hip and Thorax
        8: shoulders,  # Thorax: midpoint of the shoulders
        9: {"nose": 1.0},  # Neck/Nose: the COCO nose
        # Head: (1 + a) * eye midpoint - a * Thorax
        10: {"left_eye": (1 + a) / 2, "right_eye": (1 + a) / 2,
             "left_shoulder": -a / 2, "right_shoulder": -a / 2},
        11: {"left_shoulder": 1.0}, 12: {"left_elbow": 1.0}, 13: {"left_wrist": 1.0},
        14: {"right_shoulder": 1.0}, 15: {"right_elbow": 1.0}, 16: {"right_wrist": 1.0},
    }


def _coco_matrix() -> tuple[np.ndarray, np.ndarray]:
    """(17 H36M, 17 COCO) weight matrix and the boolean mask of each joint's sources."""
    weights = np.zeros((NUM_JOINTS, NUM_JOINTS))
    for h36m, sources in _coco_derivation().items():
        for name, w in sources.items():
            weights[h36m, _COCO[name]] = w
    return weights, weights != 0


_COCO_WEIGHTS, _COCO_SOURCES = _coco_matrix()


def keypoint_arrays(kp: np.ndarray, conf: np.ndarray | None, joints: int, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints (N, joints, 2) and confidences (N, joints) as float64 (confidence 1 when not given)."""
    kp = np.asarray(kp, dtype=np.float64)
    if kp.ndim != 3 or kp.shape[1:] != (joints, 2):
        raise ValueError(f"{where}: kp must have shape (N, {joints}, 2), found {kp.shape}")
    conf = np.ones(kp.shape[:2]) if conf is None else np.asarray(conf, dtype=np.float64)
    if conf.shape != kp.shape[:2]:
        raise ValueError(f"{where}: conf must have shape {kp.shape[:2]}, found {conf.shape}")
    return kp, conf


def coco17_to_h36m17(kp: np.ndarray, conf: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """COCO-17 keypoints (N, 17, 2) and confidences (N, 17) to the Human3.6M-17 layout.

    Derived joints (Hip, Spine, Thorax, Head) take the minimum confidence of their sources.
    See docs/keypoints.md for the derivation and its known biases (COCO hips sit wider than H36M's).
    """
    kp, conf = keypoint_arrays(kp, conf, NUM_JOINTS, "coco17_to_h36m17")
    nan = np.isnan(kp).any(axis=-1)  # (N, 17 COCO)
    xy = np.einsum("hc,ncd->nhd", _COCO_WEIGHTS, np.where(nan[..., None], 0.0, kp))  # (N, 17 H36M, 2)
    xy[(nan[:, None, :] & _COCO_SOURCES[None]).any(axis=-1)] = np.nan  # NaN only where a source is NaN
    masked = np.where(_COCO_SOURCES[None], conf[:, None, :], np.inf)  # (N, 17 H36M, 17 COCO)
    return xy, np.min(masked, axis=-1)  # min propagates NaN confidence (= missing)
