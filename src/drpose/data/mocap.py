"""3D-only motion capture as a pose dataset: re-centred, seen by the Human3.6M cameras, 2D by projection.

:class:`MocapDataModule` takes a file in the ``positions_3d`` layout ({subject: {action: (N, 17, 3)}},
e.g. the output of ``drpose-prepare mocap``), converts it to metres and z up, re-centres every clip in
the capture volume (as ``data/cmu/README.md`` describes), projects it with the four Human3.6M cameras
(full distortion model, :mod:`drpose.geometry.projection`) and adds detector-like errors
(:mod:`drpose.data.detector_noise`) if asked. The derived files go to a cache folder named by a hash of
everything they depend on (input files, settings and the source of the modules that derive them, so any
change regenerates them), in the format of :mod:`drpose.data.pose_file`, and are read back through
:mod:`drpose.data.videopose`.
"""

from __future__ import annotations

import sys
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from drpose.data import detector_noise, pose_file
from drpose.data.detector_noise import DetectorNoiseConfig, apply_detector_noise
from drpose.data.pose_file import write_camera_file, write_pose_file
from drpose.data.validation import (
    PoseDataError,
    check_pose_array,
    config_from_mapping,
    load_npz,
    require_file,
    require_mapping,
)
from drpose.data.videopose import VideoPoseDataModule
from drpose.geometry import axes, cameras, projection
from drpose.geometry.axes import UP_AXES, metres_per_unit, y_up_to_z_up
from drpose.geometry.calibration import load_cameras
from drpose.geometry.cameras import Camera
from drpose.geometry.projection import metadata_2d, project_to_pixels
from drpose.geometry.skeleton import NUM_JOINTS
from drpose.io import code_digest, digest, file_digest

SOURCE_UNITS = ("cm", "m", "mm")  # the units data.units accepts
NOISE_KINDS = {"none": "gt", "detector": "detector"}  # data.noise -> the 2D file's keypoints name
# The modules whose source is part of the cache key of the files derived here.
DERIVING_MODULES = (cameras, projection, axes, detector_noise, pose_file)


def to_metres_z_up(positions: np.ndarray, units: str, up_axis: str, where: str = "data") -> np.ndarray:
    """(N, J, 3) in ``units`` with ``up_axis`` up -> metres, z up (:mod:`drpose.geometry.axes`)."""
    if units not in SOURCE_UNITS:
        raise PoseDataError(f"{where}: units must be one of {sorted(SOURCE_UNITS)}, found {units!r}")
    if up_axis not in UP_AXES:
        raise PoseDataError(f"{where}: up_axis must be one of {list(UP_AXES)}, found {up_axis!r}")
    p = np.asarray(positions, dtype=np.float64) * metres_per_unit(units)
    return y_up_to_z_up(p) if up_axis == "y" else p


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
        meta = metadata_2d() | {"noise": asdict(noise), "noise_seed": noise_seed}
        write_pose_file(root / f"data_2d_{stem}_detector.npz", "positions_2d", detected, meta)
    gt = {s: {a: list(v) for a, v in c.items()} for s, c in exact.items()}
    write_pose_file(root / f"data_2d_{stem}_gt.npz", "positions_2d", gt, metadata_2d())


# --- the DataModule -----------------------------------------------------------------------------------

class MocapDataModule(VideoPoseDataModule):
    """A user's 3D-only mocap file (``positions_3d`` layout) seen by the four Human3.6M cameras.

    ``path``: the mocap ``.npz`` ({subject: {action: (N, 17, 3)}}) in ``units`` ('m', 'cm', 'mm') with
    ``up_axis`` ('z' or 'y') up. Every clip is re-centred (:func:`recentre_clip`) on ``volume_center``
    (world x, y, metres) within ``volume_radius`` and seen by the cameras of ``camera_subject`` in
    ``camera_file``. ``noise``: 'none' (exact 2D) or 'detector' (:mod:`drpose.data.detector_noise` with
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
            code_digest(*DERIVING_MODULES, sys.modules[__name__]),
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
