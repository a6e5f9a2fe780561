"""MPI-INF-3DHP test set from the converted ``data_test_3dhp.npz`` (docs/method.md#mpi-inf-3dhp-data).

The file holds ``data`` = {TS1..TS6: {valid (N,), data_3d (N, 17, 3) mm (annot3, camera frame),
data_2d (N, 17, 2) px}} in 3DHP joint order. Only valid frames are kept; joints are put in Human3.6M
order with :data:`MPI3DHP_TO_H36M`; 3D becomes root-relative metres with the pelvis kept as ``root``.

Only the test split is read: the paper's protocol trains on Human3.6M and tests here (cross-dataset).

Cameras (linear, no distortion). The published intrinsics are in millimetres on the sensor; with
``m = resolution / sensor size`` pixels per mm (the same in x and y for both cameras):
``f_px = f_mm * m`` and ``c_px = c_mm * m + resolution / 2``, then the usual normalisation
(:meth:`drpose.geometry.cameras.Camera.intrinsic_vector`), i.e. ``f = 2 f_mm / sensor_w`` and
``c = 2 c_mm / sensor_w`` (x and y alike, since m is shared).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drpose.data.datamodule import PoseDataModule
from drpose.data.dataset import PoseArrays
from drpose.data.validation import (
    PoseDataError,
    check_pose_array,
    load_npz,
    require_keys,
    require_known,
    require_mapping,
)
from drpose.geometry.cameras import Camera, normalize_screen_coordinates
from drpose.geometry.skeleton import NUM_JOINTS
from drpose.protocols import MPI3DHP_SEQUENCES

# Human3.6M joint i takes 3DHP joint MPI3DHP_TO_H36M[i].
MPI3DHP_TO_H36M = (14, 8, 9, 10, 11, 12, 13, 15, 1, 16, 0, 5, 6, 7, 2, 3, 4)
SCENE_NAMES = ["GS", "noGS", "Outdoor"]
SCENE_OF_SEQUENCE = {"TS1": 0, "TS2": 0, "TS3": 1, "TS4": 1, "TS5": 2, "TS6": 2}


@dataclass(frozen=True)
class SensorCamera:
    """A 3DHP test camera as published: focal length and principal-point offset in mm on the sensor."""

    focal_mm: float
    center_mm: tuple[float, float]
    sensor_mm: tuple[float, float]
    res_w: int
    res_h: int

    def to_camera(self, name: str) -> Camera:
        """The pixel-unit :class:`Camera` (identity extrinsics, no distortion)."""
        mx, my = self.res_w / self.sensor_mm[0], self.res_h / self.sensor_mm[1]  # pixels per mm
        return Camera(
            id=name,
            center=(self.center_mm[0] * mx + self.res_w / 2, self.center_mm[1] * my + self.res_h / 2),
            focal_length=(self.focal_mm * mx, self.focal_mm * my),
            radial=(0.0, 0.0, 0.0), tangential=(0.0, 0.0),
            res_w=self.res_w, res_h=self.res_h,
            orientation=(1.0, 0.0, 0.0, 0.0), translation=(0.0, 0.0, 0.0),
        )


# Public 3DHP test-set calibration (docs/method.md gives these values rounded).
STUDIO_CAMERA = SensorCamera(7.32506, (-0.0322884, 0.0929296), (10.0, 10.0), 2048, 2048)  # TS1-TS4
OUTDOOR_CAMERA = SensorCamera(8.770747185, (-0.104908645, 0.104899704), (10.0, 5.625), 1920, 1080)  # TS5-6


def sequence_camera(sequence: str) -> Camera:
    """The camera of a test sequence: the studio camera for TS1-TS4, the outdoor one for TS5-TS6."""
    require_known([sequence], MPI3DHP_SEQUENCES, "3DHP test sequence", "MPI-INF-3DHP")
    return (OUTDOOR_CAMERA if sequence in ("TS5", "TS6") else STUDIO_CAMERA).to_camera(sequence)


def read_3dhp_test(path: str | Path, sequences: Sequence[str] = MPI3DHP_SEQUENCES, stride: int = 1) -> PoseArrays:
    """Valid frames of ``sequences``; ``action`` and ``subject`` index the sequence, ``scene`` its scene."""
    if stride < 1:
        raise PoseDataError(f"stride must be a positive integer, found {stride}")
    data = load_npz(path, ["data"], "3DHP test file")["data"]
    require_mapping(data, f"{path}: 'data'", "a dict {sequence: {valid, data_3d, data_2d}}")
    sequences = list(sequences)
    require_known(sequences, data, "sequence", f"{path} ('data')")
    parts = [_sequence_rows(path, seq, data[seq], i, stride) for i, seq in enumerate(sequences)]
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return PoseArrays(
        pose_2d=cat["pose_2d"], pose_3d=cat["pose_3d"], root=cat["root"], camera=cat["camera"],
        action=cat["index"], subject=cat["index"], action_names=sequences, subject_names=sequences,
        scene=cat["scene"], scene_names=list(SCENE_NAMES), resolution=cat["resolution"],
    )


def _sequence_rows(path: str | Path, seq: str, entry: Any, index: int, stride: int) -> dict[str, np.ndarray]:
    where = f"{path}: data[{seq!r}]"
    require_mapping(entry, where, "a dict with keys valid, data_3d, data_2d")
    require_keys(entry, ("valid", "data_3d", "data_2d"), where)
    valid = np.asarray(entry["valid"])
    if valid.ndim != 1:
        raise PoseDataError(f"{where}['valid']: expected shape (frames,), found {tuple(valid.shape)}")
    keep = np.flatnonzero(valid.astype(bool))[::stride]
    raw3, raw2 = np.asarray(entry["data_3d"]), np.asarray(entry["data_2d"])
    for name, arr in (("data_3d", raw3), ("data_2d", raw2)):
        if arr.ndim == 0 or len(arr) != len(valid):
            raise PoseDataError(
                f"{where}['{name}']: shape {tuple(arr.shape)} does not match the {len(valid)} frames of 'valid'"
            )
    # Invalid frames may hold garbage (NaN) in the release: only the kept ones are checked.
    p3 = check_pose_array(raw3[keep], f"{where}['data_3d'] (valid frames)", (NUM_JOINTS,), 3, frames=keep)
    p2 = check_pose_array(raw2[keep], f"{where}['data_2d'] (valid frames)", (NUM_JOINTS,), 2, frames=keep)
    p3 = p3[:, list(MPI3DHP_TO_H36M)].astype(np.float64) * 1e-3  # (F, 17, 3) H36M order, metres
    p2 = p2[:, list(MPI3DHP_TO_H36M)].astype(np.float64)  # (F, 17, 2) pixels
    cam = sequence_camera(seq)
    root = p3[:, 0]  # (F, 3) pelvis, camera frame
    f = len(keep)
    return {
        "pose_3d": (p3 - root[:, None]).astype(np.float32),
        "root": root.astype(np.float32),
        "pose_2d": normalize_screen_coordinates(p2, cam.res_w, cam.res_h).astype(np.float32),
        "camera": np.broadcast_to(cam.intrinsic_vector(), (f, 9)),
        "index": np.full(f, index, dtype=np.int64),
        "scene": np.full(f, SCENE_OF_SEQUENCE[seq], dtype=np.int64),
        "resolution": np.broadcast_to(np.array([cam.res_w, cam.res_h], dtype=np.int64), (f, 2)),
    }


class MPIINF3DHPDataModule(PoseDataModule):
    """3DHP test set (TS1..TS6 as ``test_subjects``) for cross-dataset evaluation; no train/val split."""

    plain_average = "frames"  # plain */mpjpe: mean over frames, as the 3DHP literature; *_seqwise: over the six sequences

    def __init__(
        self,
        root: str | Path,
        file_test: str = "data_test_3dhp.npz",
        test_subjects: Sequence[str] = MPI3DHP_SEQUENCES,
        **kwargs: Any,
    ) -> None:
        super().__init__(test_subjects=test_subjects, **kwargs)
        self.root = Path(root)
        self.path_test = self.root / file_test

    def load_split(self, split: str) -> PoseArrays:
        """The 'test' split (valid frames, ``test_stride``); 'train' and 'val' do not exist here."""
        if split != "test":
            raise PoseDataError(
                f"MPI-INF-3DHP provides only the test split here (the protocol trains on Human3.6M); "
                f"asked for {split!r}"
            )
        return read_3dhp_test(self.path_test, self.test_subjects, stride=self.test_stride)
