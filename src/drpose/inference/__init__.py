"""Inference on users' data: reading 2D keypoints, converting layouts, filling missing joints."""

from drpose.inference.keypoints import (
    COCO17_NAMES,
    DEFAULT_CONF_THRESHOLD,
    DEFAULT_MAX_MISSING_SHARE,
    LAYOUTS,
    FilledKeypoints,
    Intrinsics,
    Keypoints2D,
    coco17_to_h36m17,
    fill_missing,
    load_keypoints,
    normalize_for_model,
)

__all__ = [
    "COCO17_NAMES", "DEFAULT_CONF_THRESHOLD", "DEFAULT_MAX_MISSING_SHARE", "LAYOUTS", "FilledKeypoints",
    "Intrinsics", "Keypoints2D", "coco17_to_h36m17", "fill_missing", "load_keypoints", "normalize_for_model",
]
