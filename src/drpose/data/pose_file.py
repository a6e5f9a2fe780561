"""drpose's pose files: the VideoPose3D layout plus a pickle-free copy, and derived calibration files.

Files written by drpose (:mod:`drpose.data.mocap`, :mod:`drpose.data.synthetic`) hold the VideoPose3D
layout, whose nested dicts need ``allow_pickle=True``, for the reader and for other VideoPose3D tools, and
the same poses again in a pickle-free form that :func:`read_pose_file_without_pickle` reads with
``allow_pickle=False``: ``clip_names`` (K, 2) str [subject, action], ``clip_frames`` (K,) int64,
``flat_poses`` (sum of frames, 17, 3) for 3D or (cameras, sum of frames, 17, 2) for 2D, the clips
concatenated in ``clip_names`` order, and ``metadata_json``. All files are written atomically.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drpose.data.validation import PoseDataError, require_file, require_known
from drpose.io import atomic_write_json, atomic_write_npz


def _object(value: Any) -> np.ndarray:
    """A 0-d object array holding ``value`` (how VideoPose3D stores its dicts)."""
    holder = np.empty((), dtype=object)
    holder[()] = value
    return holder


def write_pose_file(
    path: str | Path, key: str, clips: Mapping[str, Mapping[str, Any]], metadata: Mapping[str, Any]
) -> Path:
    """Write ``key`` = {subject: {action: poses}} in the VideoPose3D layout plus its pickle-free copy.

    ``key`` is ``positions_3d`` (poses (N, 17, 3)) or ``positions_2d`` (a list of per-camera
    (N, 17, 2) arrays); see the module docstring for the pickle-free keys.
    """
    names = [(s, a) for s in clips for a in clips[s]]
    if key == "positions_3d":
        per_clip = [np.asarray(clips[s][a], dtype=np.float32) for s, a in names]  # (N, 17, 3) each
        flat = np.concatenate(per_clip)  # (sum N, 17, 3)
        nested: dict[str, dict[str, Any]] = {s: {} for s in clips}
        for (s, a), p in zip(names, per_clip):
            nested[s][a] = p
        stored_metadata: Any = json.dumps(metadata)  # a JSON string, as the CMU 3D file holds it
    elif key == "positions_2d":
        per_clip = [np.stack(clips[s][a]).astype(np.float32) for s, a in names]  # (cams, N, 17, 2) each
        flat = np.concatenate(per_clip, axis=1)  # (cams, sum N, 17, 2)
        nested = {s: {} for s in clips}
        for (s, a), p in zip(names, per_clip):
            nested[s][a] = list(p)
        stored_metadata = _object(dict(metadata))  # a dict, as VideoPose3D's 2D files hold it
    else:
        raise ValueError(f"write_pose_file: key must be 'positions_3d' or 'positions_2d', found {key!r}")
    return atomic_write_npz(path, {
        key: _object(nested),
        "metadata": stored_metadata,
        "metadata_json": np.array(json.dumps(metadata)),
        "clip_names": np.array(names, dtype=str).reshape(-1, 2),
        "clip_frames": np.array([p.shape[-3] for p in per_clip], dtype=np.int64),
        "flat_poses": flat,
    })


def read_pose_file_without_pickle(path: str | Path) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """Poses and metadata of a file written by :func:`write_pose_file`, read with ``allow_pickle=False``.

    Returns ({subject: {action: (N, 17, 3) or [cams x (N, 17, 2)]}}, metadata).
    """
    path = require_file(path, "pose file")
    flat_keys = ("clip_names", "clip_frames", "flat_poses", "metadata_json")
    with np.load(path, allow_pickle=False) as archive:
        missing = [k for k in flat_keys if k not in archive.files]
        if missing:
            raise PoseDataError(
                f"{path} has no pickle-free copy (missing keys {missing}); "
                "only files written by drpose have one"
            )
        names, frames, flat = archive["clip_names"], archive["clip_frames"], archive["flat_poses"]
        metadata = json.loads(str(archive["metadata_json"]))
    out: dict[str, dict[str, Any]] = {}
    for (subject, action), end, n in zip(names, np.cumsum(frames), frames):
        clip = flat[end - n : end] if flat.ndim == 3 else list(flat[:, end - n : end])
        out.setdefault(str(subject), {})[str(action)] = clip
    return out, metadata


def write_camera_file(
    path: str | Path, camera_file: str | Path, camera_subject: str, subjects: Sequence[str]
) -> Path:
    """A calibration JSON giving every one of ``subjects`` the extrinsics of ``camera_subject``."""
    camera_file = require_file(camera_file, "camera file")
    data = json.loads(camera_file.read_text())
    extrinsics = data.get("extrinsics", {})
    require_known([camera_subject], extrinsics, "camera subject", f"camera file {camera_file}")
    derived = {
        "description": f"intrinsics of {camera_file.name}, extrinsics of {camera_subject} for every subject",
        "intrinsics": data["intrinsics"],
        "extrinsics": {s: extrinsics[camera_subject] for s in subjects},
    }
    return atomic_write_json(path, derived, indent=1)
