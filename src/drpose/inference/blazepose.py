"""The BlazePose-33 keypoint layout (MediaPipe Pose) and its conversion to Human3.6M-17 (docs/keypoints.md).

BlazePose's 33 landmarks hold the 17 COCO keypoints (same body points, other indices) plus eye corners,
mouth, hands and feet. The conversion picks those 17 and applies the COCO-17 rule
(:func:`~drpose.inference.layouts.coco17_to_h36m17`), so both detectors give the same H36M joints.
"""

from __future__ import annotations

import numpy as np

from drpose.inference.layouts import COCO17_NAMES, coco17_to_h36m17, keypoint_arrays

BLAZEPOSE33_NAMES = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye", "right_eye_outer",
    "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder", "right_shoulder", "left_elbow",
    "right_elbow", "left_wrist", "right_wrist", "left_pinky", "right_pinky", "left_index", "right_index",
    "left_thumb", "right_thumb", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
    "right_ankle", "left_heel", "right_heel", "left_foot_index", "right_foot_index",
)
NUM_BLAZEPOSE = len(BLAZEPOSE33_NAMES)
# The BlazePose landmark of each COCO-17 keypoint, by name (the eye centres, not the corners; ankles, not heels).
BLAZEPOSE_OF_COCO17 = tuple(BLAZEPOSE33_NAMES.index(name) for name in COCO17_NAMES)


def blazepose33_to_coco17(kp: np.ndarray, conf: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """BlazePose-33 (N, 33, 2) and scores (N, 33) to COCO-17 (N, 17, 2) and (N, 17): a selection."""
    kp, conf = keypoint_arrays(kp, conf, NUM_BLAZEPOSE, "blazepose33_to_coco17")
    idx = list(BLAZEPOSE_OF_COCO17)
    return kp[:, idx], conf[:, idx]


def blazepose33_to_h36m17(kp: np.ndarray, conf: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """BlazePose-33 (N, 33, 2) and scores (N, 33) to Human3.6M-17 (N, 17, 2) and (N, 17), via COCO-17."""
    return coco17_to_h36m17(*blazepose33_to_coco17(kp, conf))
