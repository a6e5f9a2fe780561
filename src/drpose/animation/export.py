"""``prediction.npz`` -> ``prediction.bvh`` (+ ``prediction_held.txt``): the steps of docs/animation.md."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drpose.animation.bvh_writer import write_bvh
from drpose.animation.hierarchy import end_sites, offsets
from drpose.animation.prediction_file import PredictedSequence, read_prediction
from drpose.animation.rotations import continuous_euler, fit_rotations
from drpose.animation.sequence import (
    bone_lengths,
    camera_to_world,
    held_source,
    rescale_bones,
    usable,
)
from drpose.errors import UserError
from drpose.io import atomic_write_text

log = logging.getLogger("drpose")


@dataclass(frozen=True)
class Animation:
    """What the BVH holds: ``points`` (F, 17, 3) the joints it animates (world frame, cm: the predicted pose,
    held frames filled, bones rescaled to ``lengths`` (17,)), ``local`` (F, joints, 3, 3) and ``euler`` (F,
    joints, 3) degrees the joint rotations, ``held`` (F,) the frames that repeat an earlier one."""

    points: np.ndarray
    lengths: np.ndarray
    local: np.ndarray
    euler: np.ndarray
    held: np.ndarray


def animate(points: np.ndarray, valid: np.ndarray, name: str) -> Animation:
    """Fit the animation to (F, 17, 3) world-frame joints (cm); ``name`` labels errors."""
    ok = usable(points, valid)
    source = held_source(ok, name)  # (F,)
    shown = points[source]
    lengths = bone_lengths(points[ok])
    rescaled = rescale_bones(shown, lengths)
    local = fit_rotations(rescaled)
    return Animation(rescaled, lengths, local, continuous_euler(local), ~ok)


def held_path(bvh: Path) -> Path:
    """The sidecar mask beside ``prediction.bvh``: ``prediction_held.txt``."""
    return bvh.with_name(f"{bvh.stem}_held.txt")


def write_animation(anim: Animation, bvh: str | Path, fps: float) -> Path:
    """The BVH and its held-frame mask (one line per frame: 1 held, 0 its own pose; ``#`` header lines)."""
    bvh = Path(bvh)
    write_bvh(bvh, offsets(anim.lengths), end_sites(anim.lengths), anim.points[:, 0], anim.euler, fps)
    mask = "\n".join(str(int(h)) for h in anim.held)
    atomic_write_text(held_path(bvh), f"# {bvh.name}: 1 = frame held (no usable pose: the last usable one is "
                                      f"repeated), 0 = its own pose; one line per BVH frame\n{mask}\n")
    return bvh


def world_points(seq: PredictedSequence) -> np.ndarray:
    """(N, 17, 3) the predicted joints in the BVH world frame, cm: pose + estimated root (NaN stays NaN)."""
    with np.errstate(invalid="ignore"):
        return camera_to_world(seq.poses + seq.root[:, None])


def frame_rate(seq: PredictedSequence, fps: float | None, name: str) -> float:
    """``fps`` if given, else the file's; a UserError when neither is a positive number."""
    rate = fps if fps is not None else seq.fps
    if not (isinstance(rate, float | int) and math.isfinite(rate) and rate > 0):
        raise UserError(f"{name}: no frame rate (fps is {seq.fps}); give one with --fps (BVH needs a frame time)")
    return float(rate)


def prediction_to_bvh(prediction: str | Path, bvh: str | Path | None = None, fps: float | None = None) -> Path:
    """Write ``bvh`` (default: beside ``prediction`` with the suffix .bvh) from a prediction file; ``fps``
    overrides the file's frame rate and is needed when the file has none (a keypoint file or photos)."""
    prediction = Path(prediction)
    seq = read_prediction(prediction)
    rate = frame_rate(seq, fps, str(prediction))
    anim = animate(world_points(seq), seq.valid, str(prediction))
    out = write_animation(anim, bvh if bvh is not None else prediction.with_suffix(".bvh"), rate)
    if anim.held.any():
        log.warning("%s: %d of %d frames held the last usable pose (%s)", out, anim.held.sum(), len(anim.held),
                    held_path(out).name)
    return out
