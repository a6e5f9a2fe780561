"""Pose metrics: pure functions (:mod:`.functional`), training losses (:mod:`.losses`), DDP-correct
torchmetrics classes (:mod:`.pose_error`) and smoothness over time (:mod:`.temporal`)."""

from drpose.metrics.functional import (
    AUC_THRESHOLDS_MM,
    PCK_EXCLUDED_JOINTS,
    PCK_JOINTS,
    auc,
    auc_from_errors,
    mpjpe,
    p_mpjpe,
    pck,
    pck_from_errors,
    per_joint_error,
    procrustes_align,
)
from drpose.metrics.losses import JOINT_WEIGHTS, mpjpe_loss, weighted_mpjpe
from drpose.metrics.pose_error import PCKMetric, PoseErrorMetric, distributed_padding_mask
from drpose.metrics.temporal import TemporalErrorMetric, acceleration_error, velocity_error

__all__ = [
    "AUC_THRESHOLDS_MM", "JOINT_WEIGHTS", "PCK_EXCLUDED_JOINTS", "PCK_JOINTS", "PCKMetric", "PoseErrorMetric",
    "TemporalErrorMetric", "acceleration_error", "auc", "auc_from_errors", "distributed_padding_mask", "mpjpe",
    "mpjpe_loss", "p_mpjpe", "pck",
    "pck_from_errors", "per_joint_error", "procrustes_align", "velocity_error", "weighted_mpjpe",
]
