"""Inference on users' data: reading 2D keypoints, converting layouts, filling missing joints."""

from drpose.inference.keypoint_files import load_keypoints
from drpose.inference.keypoints import Intrinsics, Keypoints2D, normalize_for_model
from drpose.inference.layouts import COCO17_NAMES, LAYOUTS, coco17_to_h36m17
from drpose.inference.missing import DEFAULT_CONF_THRESHOLD, DEFAULT_MAX_MISSING_SHARE, FilledKeypoints, fill_missing

__all__ = [
    "COCO17_NAMES", "DEFAULT_CONF_THRESHOLD", "DEFAULT_MAX_MISSING_SHARE", "LAYOUTS", "FilledKeypoints",
    "Intrinsics", "Keypoints2D", "coco17_to_h36m17", "fill_missing", "load_keypoints", "normalize_for_model",
]
