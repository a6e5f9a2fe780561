"""3D-only motion capture as a pose dataset: re-centred, seen by the Human3.6M cameras, 2D by projection.

:class:`MocapDataModule` takes a file in the ``positions_3d`` layout ({subject: {action: (N, 17, 3)}},
e.g. the output of ``drpose-prepare mocap``), converts it to metres and z up, re-centres every clip in
the capture volume (as ``data/cmu/README.md`` describes), projects it with the four Human3.6M cameras
(full distortion model, SPEC section 2) and adds detector-like errors (:mod:`drpose.data.noise`) if asked.
The derived files go to a cache folder named by a hash of everything they depend on (input files,
settings and the source of the modules that derive them, so any change regenerates them); they are
written atomically (temporary file + rename) and read back through :mod:`drpose.data.videopose`.

Files written by drpose (here and by :mod:`drpose.data.synthetic`) hold the VideoPose3D layout, whose
nested dicts need ``allow_pickle=True``, for the reader and for other VideoPose3D tools, and the same
poses again in a pickle-free form that :func:`read_pose_file_without_pickle` reads with
``allow_pickle=False``: ``clip_names`` (K, 2) str [subject, action], ``clip_frames`` (K,) int64,
``flat_poses`` (sum of frames, 17, 3) for 3D or (cameras, sum of frames, 17, 2) for 2D, the clips
concatenated in ``clip_names`` order, and ``metadata_json``.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, fields
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

import numpy as np
import torch

from drpose.data import cameras as cameras_module
from drpose.data import noise as noise_module
from drpose.data.cameras import Camera, image_coordinates, load_cameras, project_to_2d, world_to_camera
from drpose.data.noise import DetectorNoiseConfig, apply_detector_noise
from drpose.data.skeleton import LEFT, NUM_JOINTS, RIGHT
from drpose.data.validation import (
    PoseDataError,
    check_pose_array,
    load_npz,
    require_file,
    require_known,
    require_mapping,
)
from drpose.data.videopose import VideoPoseDataModule

SOURCE_UNITS_TO_M = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
UP_AXES = ("z", "y")
NOISE_KINDS = {"none": "gt", "detector": "detector"}  # data.noise -> the 2D file's keypoints name
METADATA_2D = {
    "layout_name": "h36m", "num_joints": NUM_JOINTS, "keypoints_symmetry": [list(LEFT), list(RIGHT)],
}
T = TypeVar("T")


# --- geometry -----------------------------------------------------------------------------------------

def to_metres_z_up(positions: np.ndarray, units: str, up_axis: str, where: str = "data") -> np.ndarray:
    """(N, J, 3) in ``units`` with ``up_axis`` up -> metres, z up; y-up uses (x, y, z) -> (x, -z, y)."""
    if units not in SOURCE_UNITS_TO_M:
        raise PoseDataError(f"{where}: units must be one of {sorted(SOURCE_UNITS_TO_M)}, found {units!r}")
    if up_axis not in UP_AXES:
        raise PoseDataError(f"{where}: up_axis must be one of {list(UP_AXES)}, found {up_axis!r}")
    p = np.asarray(positions, dtype=np.float64) * SOURCE_UNITS_TO_M[units]
    if up_axis == "y":
        p = np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)  # right-handed, z up
    return p


def recentre_clip(world: np.ndarray, centre: Sequence[float], radius: float) -> np.ndarray:
    """Move a clip (N, 17, 3) so that its root trajectory's mean x, y is ``centre``; where the root then
    goes further than ``radius`` from it, scale the trajectory's x, y offsets by ``radius / farthest``.

    Every joint moves with the root (bones stay rigid); heights are untouched.
    """
    root = world[:, 0, :2]  # (N, 2)
    offset = root - root.mean(axis=0)  # the trajectory around its mean
    far = np.linalg.norm(offset, axis=-1).max()
    if far > radius:
        offset = offset * (radius / far)
    shift = np.asarray(centre, dtype=np.float64) + offset - root  # (N, 2) per-frame move of the body
    out = np.array(world, dtype=np.float64)
    out[..., :2] += shift[:, None]
    return out


def project_to_pixels(world: np.ndarray, cameras: Sequence[Camera]) -> np.ndarray:
    """World points (N, 17, 3) in metres -> pixels (cams, N, 17, 2), full Human3.6M camera model."""
    views = []
    for cam in cameras:
        xyz = world_to_camera(np.asarray(world, dtype=np.float64), cam.orientation, cam.translation)
        intrinsics = torch.from_numpy(cam.intrinsic_vector().astype(np.float64))
        norm = project_to_2d(torch.from_numpy(xyz), intrinsics)  # (N, 17, 2) normalised
        views.append(image_coordinates(norm.numpy(), cam.res_w, cam.res_h))
    return np.stack(views).astype(np.float32)


# --- configs and cache keys ---------------------------------------------------------------------------

def config_from_mapping(cls: type[T], values: Mapping[str, Any] | None, where: str) -> T:
    """A config dataclass from a (Hydra) mapping; missing keys keep their defaults, lists become tuples."""
    values = dict(values or {})
    known = [f.name for f in fields(cls)]
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise PoseDataError(f"{where}: unknown key(s) {unknown}; expected some of {known}")
    as_tuples = {
        k: tuple(v) if isinstance(v, Sequence) and not isinstance(v, str) else v for k, v in values.items()
    }
    try:
        return cls(**as_tuples)
    except ValueError as err:
        raise PoseDataError(f"{where}: {err}") from err


def digest(*parts: Any) -> str:
    """Hex SHA-256 of JSON-serialisable parts (dataclasses allowed): the cache key of derived files."""
    def plain(x: Any) -> Any:
        if hasattr(x, "__dataclass_fields__"):
            return asdict(x)
        raise TypeError(f"cannot hash {type(x).__name__}")

    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=plain).encode()).hexdigest()


def code_digest(*modules: ModuleType) -> str:
    """Hex SHA-256 of the source files of ``modules``: a code change regenerates the derived files."""
    return digest([file_digest(m.__file__) for m in modules])


def file_digest(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --- files --------------------------------------------------------------------------------------------

def _write_atomic(path: str | Path, mode: str, write: Any) -> Path:
    """Call ``write(fh)`` on a temporary file beside ``path``, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_npz_atomic(path: str | Path, arrays: Mapping[str, Any]) -> Path:
    """``np.savez`` written atomically (temporary file + rename)."""
    return _write_atomic(path, "wb", lambda fh: np.savez(fh, **arrays))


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
    return write_npz_atomic(path, {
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
    return _write_atomic(path, "w", lambda fh: fh.write(json.dumps(derived, indent=1)))


def clip_rng(seed: int, subject: str, action: str) -> np.random.Generator:
    """The random generator of one clip: depends on (seed, subject, action) only."""
    return np.random.default_rng([seed, zlib.crc32(subject.encode()), zlib.crc32(action.encode())])


def write_2d_files(
    root: Path,
    stem: str,
    world: Mapping[str, Mapping[str, np.ndarray]],
    cameras: Mapping[str, Sequence[Camera]],
    noise: DetectorNoiseConfig | None,
    noise_seed: int,
) -> None:
    """``data_2d_<stem>_gt.npz`` (exact projection) and, with ``noise``, ``data_2d_<stem>_detector.npz``."""
    exact = {s: {a: project_to_pixels(p, cameras[s]) for a, p in c.items()} for s, c in world.items()}
    if noise is not None:
        detected = {
            s: {a: list(apply_detector_noise(v, noise, clip_rng(noise_seed, s, a))) for a, v in c.items()}
            for s, c in exact.items()
        }
        meta = METADATA_2D | {"noise": asdict(noise), "noise_seed": noise_seed}
        write_pose_file(root / f"data_2d_{stem}_detector.npz", "positions_2d", detected, meta)
    gt = {s: {a: list(v) for a, v in c.items()} for s, c in exact.items()}
    write_pose_file(root / f"data_2d_{stem}_gt.npz", "positions_2d", gt, METADATA_2D)


# --- the DataModule -----------------------------------------------------------------------------------

class MocapDataModule(VideoPoseDataModule):
    """A user's 3D-only mocap file (``positions_3d`` layout) seen by the four Human3.6M cameras.

    ``path``: the mocap ``.npz`` ({subject: {action: (N, 17, 3)}}) in ``units`` ('m', 'cm', 'mm') with
    ``up_axis`` ('z' or 'y') up. Every clip is re-centred (:func:`recentre_clip`) on ``volume_center``
    (world x, y, metres) within ``volume_radius`` and seen by the cameras of ``camera_subject`` in
    ``camera_file``. ``noise``: 'none' (exact 2D) or 'detector' (:mod:`drpose.data.noise` with
    ``noise_config`` and the fixed ``noise_seed``, so the inputs never change between runs).
    The derived files live in ``cache_dir/mocap-<hash of everything they depend on>/``.
    """

    def __init__(
        self,
        path: str | Path,
        cache_dir: str | Path,
        camera_file: str | Path,
        units: str = "mm",
        up_axis: str = "z",
        camera_subject: str = "S9",
        volume_center: Sequence[float] = (0.0, 0.0),
        volume_radius: float = 1.5,
        noise: str = "detector",
        noise_seed: int = 0,
        noise_config: Mapping[str, Any] | None = None,
        skip_actions: Sequence[str] = (),
        val_clip_every: int = 0,
        **kwargs: Any,
    ) -> None:
        if noise not in NOISE_KINDS:
            raise PoseDataError(f"data.noise: expected one of {list(NOISE_KINDS)}, found {noise!r}")
        to_metres_z_up(np.zeros((1, NUM_JOINTS, 3)), units, up_axis, where="data")  # checks both options
        if len(volume_center) != 2 or not volume_radius > 0:
            raise PoseDataError(
                "data.volume_center must be [x, y] and data.volume_radius > 0, "
                f"found {list(volume_center)} and {volume_radius}"
            )
        self.source = require_file(path, "mocap 3D file (data.path)")
        self.source_camera_file = require_file(camera_file, "camera file (data.camera_file)")
        self.source_units, self.up_axis, self.camera_subject = units, up_axis, camera_subject
        self.volume_center = (float(volume_center[0]), float(volume_center[1]))
        self.volume_radius = float(volume_radius)
        self.noise, self.noise_seed = noise, int(noise_seed)
        self.noise_config = config_from_mapping(DetectorNoiseConfig, noise_config, "data.noise_config")
        key = digest(
            code_digest(cameras_module, noise_module, sys.modules[__name__]),
            file_digest(self.source), file_digest(self.source_camera_file), units, up_axis,
            camera_subject, self.volume_center, self.volume_radius, noise, self.noise_seed,
            self.noise_config if noise == "detector" else None,
        )
        super().__init__(
            root=Path(cache_dir) / f"mocap-{key[:16]}", file_3d="data_3d_mocap.npz",
            file_2d="data_2d_mocap_{keypoints}.npz", keypoints=NOISE_KINDS[noise], camera_file="cameras.json",
            units="m", skip_actions=skip_actions, val_clip_every=val_clip_every, **kwargs,
        )

    def ensure_files(self) -> None:
        """Derive the camera, 3D and 2D files into the cache folder unless they are all there."""
        if all(p.is_file() for p in (self.path_3d, self.path_2d, self.camera_path)):
            return
        world = self._world_clips()
        write_camera_file(self.camera_path, self.source_camera_file, self.camera_subject, list(world))
        meta = {
            "units": "m", "up_axis": "z", "source": str(self.source), "source_units": self.source_units,
            "source_up_axis": self.up_axis,
            "recentred": {"center_m": self.volume_center, "radius_m": self.volume_radius},
            "cameras": f"the four Human3.6M cameras with the extrinsics of {self.camera_subject}",
        }
        write_pose_file(self.path_3d, "positions_3d", world, meta)
        noise = self.noise_config if self.noise == "detector" else None
        write_2d_files(self.root, "mocap", world, load_cameras(self.camera_path), noise, self.noise_seed)

    def _world_clips(self) -> dict[str, dict[str, np.ndarray]]:
        """The source clips checked, in metres, z up, re-centred: {subject: {action: (N, 17, 3)}}."""
        what = "mocap 3D file (data.path)"
        clips = load_npz(self.source, ["positions_3d"], what)["positions_3d"]
        where = f"{what} {self.source}: 'positions_3d'"
        require_mapping(clips, where, "a dict {subject: {action: (N, 17, 3)}}")
        world: dict[str, dict[str, np.ndarray]] = {}
        for subject, actions in clips.items():
            require_mapping(actions, f"{where}[{subject!r}]", "a dict {action: (N, 17, 3)}")
            world[str(subject)] = {}
            for action, value in actions.items():
                at = f"{what} {self.source}: positions_3d[{subject!r}][{action!r}]"
                p = check_pose_array(value, at, (NUM_JOINTS,), 3)  # (N, 17, 3)
                p = to_metres_z_up(p, self.source_units, self.up_axis, at)
                world[str(subject)][str(action)] = recentre_clip(p, self.volume_center, self.volume_radius)
        return world
