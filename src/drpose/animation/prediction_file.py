"""Reading a ``prediction.npz`` of ``predict.py`` for the BVH export: the keys it needs, checked."""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drpose.errors import UserError
from drpose.geometry.skeleton import NUM_JOINTS


@dataclass(frozen=True)
class PredictedSequence:
    """The refined poses in the camera frame, millimetres: ``poses`` (N, 17, 3) root-relative, ``root`` (N, 3)
    the estimated root, ``valid`` (N,) False where no person was found; ``fps`` NaN when the input had none."""

    poses: np.ndarray
    root: np.ndarray
    valid: np.ndarray
    fps: float


def _array(data: np.lib.npyio.NpzFile, path: Path, key: str, shape: str, check) -> np.ndarray:
    if key not in data.files:
        raise UserError(f"{path}: no '{key}' array (expected {shape}; found {', '.join(sorted(data.files)) or 'none'}); "
                        f"is it a prediction.npz written by predict.py?")
    try:
        value = data[key]
    except ValueError as err:  # object arrays need pickle, which is never allowed here
        raise UserError(f"{path}: '{key}' cannot be read without pickle ({err}); expected {shape}") from None
    if not check(value):
        raise UserError(f"{path}: '{key}' has shape {value.shape} and dtype {value.dtype}; expected {shape}")
    return value


def read_prediction(path: str | Path) -> PredictedSequence:
    """``pose_3d``, ``root``, ``valid`` and ``fps`` of a prediction file; a missing or malformed key is one
    :class:`UserError` naming the file, the key and what was expected."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such file (expected a prediction.npz written by predict.py)")
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as err:
        raise UserError(f"{path}: not a readable .npz file ({err})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise UserError(f"{path}: a single .npy array, expected a prediction.npz with named arrays")
    with data:
        poses = _array(data, path, "pose_3d", "(N, 17, 3) floats, N >= 1",
                       lambda v: v.ndim == 3 and v.shape[1:] == (NUM_JOINTS, 3) and len(v) >= 1
                       and np.issubdtype(v.dtype, np.floating))
        n = len(poses)
        root = _array(data, path, "root", f"({n}, 3) floats", lambda v: v.shape == (n, 3)
                      and np.issubdtype(v.dtype, np.floating))
        valid = _array(data, path, "valid", f"({n},) booleans", lambda v: v.shape == (n,) and v.dtype == bool)
        fps = math.nan
        if "fps" in data.files:
            fps = float(_array(data, path, "fps", "a scalar float", lambda v: v.shape == ()
                               and np.issubdtype(v.dtype, np.floating)))
    return PredictedSequence(poses.astype(np.float64), root.astype(np.float64), valid, fps)
