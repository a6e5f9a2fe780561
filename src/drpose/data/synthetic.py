"""Synthetic embedded dataset: smooth, plausible pose sequences from a joint-angle model.

The generator drives a kinematic chain of the Human3.6M-17 skeleton with joint angles (sinusoids of the
motion plus Gaussian-smoothed noise), clipped to joint limits; bones have Human3.6M-like lengths scaled per
subject and stay rigid (:mod:`drpose.data.synthetic_body`; motions and clips:
:mod:`drpose.data.synthetic_motions`). World frame: metres, z up, floor at z = 0; the root stays within
``volume_radius`` of the capture-volume centre. :class:`SyntheticDataModule` turns it into VideoPose3D files
seen by the Human3.6M cameras (exact and detector-like 2D) and reads them back.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from drpose.data import mocap as mocap_module
from drpose.data import synthetic_body, synthetic_motions
from drpose.data.datamodule import check_disjoint
from drpose.data.detector_noise import DetectorNoiseConfig
from drpose.data.mocap import DERIVING_MODULES, write_2d_files
from drpose.data.pose_file import write_pose_file
from drpose.data.synthetic_motions import SyntheticConfig, generate_synthetic
from drpose.data.validation import PoseDataError, config_from_mapping, require_file, require_known
from drpose.data.videopose import VideoPoseDataModule
from drpose.geometry.calibration import load_cameras
from drpose.io import code_digest, digest, file_digest


class SyntheticDataModule(VideoPoseDataModule):
    """The embedded default dataset: synthetic people seen by the Human3.6M cameras (``data=synthetic``).

    Each subject is a distinct synthetic person (own bone lengths and clips) seen by the cameras of the
    Human3.6M subject of the same name in ``camera_file`` (default: train S1 S5 S6 S7, val S8, test S9
    S11). Training subjects get ``train_clips`` clips each, validation ``val_clips``, test
    ``test_clips``, of ``generator.frames_per_clip`` frames. ``ensure_files`` writes, under
    ``cache_dir/synthetic-<hash of everything the files depend on>/``, the 3D file (metres), the exact
    2D (``keypoints: gt``) and the detector-like 2D (``keypoints: detector``, ``noise_config`` with the
    fixed ``noise_seed``), in the VideoPose3D layout plus a pickle-free copy (:mod:`drpose.data.pose_file`).
    """

    def __init__(
        self,
        cache_dir: str | Path,
        camera_file: str | Path,
        keypoints: str = "detector",
        motion_seed: int = 0,
        noise_seed: int = 1,
        train_clips: int = 8,
        val_clips: int = 6,
        test_clips: int = 5,
        generator: Mapping[str, Any] | None = None,
        noise_config: Mapping[str, Any] | None = None,
        train_subjects: Sequence[str] = ("S1", "S5", "S6", "S7"),
        val_subjects: Sequence[str] = ("S8",),
        test_subjects: Sequence[str] = ("S9", "S11"),
        val_clip_every: int = 0,
        **kwargs: Any,
    ) -> None:
        if keypoints not in ("gt", "detector"):
            raise PoseDataError(f"data.keypoints: expected 'gt' or 'detector', found {keypoints!r}")
        check_disjoint(train_subjects, val_subjects, test_subjects)  # before the people are numbered by split
        self.clips_per_subject: dict[str, int] = {}
        splits = (
            ("train", train_subjects, train_clips), ("val", val_subjects, val_clips),
            ("test", test_subjects, test_clips),
        )
        for split, subjects, count in splits:
            for subject in subjects:
                if count < 1:
                    raise PoseDataError(
                        f"data.{split}_clips: expected at least 1 clip per subject, found {count}"
                    )
                self.clips_per_subject[str(subject)] = int(count)
        self.config = config_from_mapping(SyntheticConfig, generator, "data.generator")
        self.fps = float(self.config.fps)
        self.noise_config = config_from_mapping(DetectorNoiseConfig, noise_config, "data.noise_config")
        self.motion_seed, self.noise_seed = int(motion_seed), int(noise_seed)
        self.source_camera_file = require_file(camera_file, "camera file (data.camera_file)").resolve()
        key = digest(
            code_digest(*DERIVING_MODULES, mocap_module, synthetic_body, synthetic_motions, sys.modules[__name__]),
            self.config, self.motion_seed, list(self.clips_per_subject.items()),
            file_digest(self.source_camera_file), self.noise_config, self.noise_seed,
        )
        super().__init__(
            root=Path(cache_dir) / f"synthetic-{key[:16]}", file_3d="data_3d_synthetic.npz",
            file_2d="data_2d_synthetic_{keypoints}.npz", keypoints=keypoints,
            camera_file=self.source_camera_file, units="m", skip_actions=(), val_clip_every=val_clip_every,
            train_subjects=train_subjects, val_subjects=val_subjects, test_subjects=test_subjects, **kwargs,
        )

    def ensure_files(self) -> None:
        """Generate the 3D file and both 2D files unless they are all in the cache folder."""
        wanted = [self.path_3d] + [self.root / f"data_2d_synthetic_{k}.npz" for k in ("gt", "detector")]
        if all(p.is_file() for p in wanted):
            return
        cameras = load_cameras(self.source_camera_file)
        where = f"camera file {self.source_camera_file} (data.camera_file)"
        require_known(self.clips_per_subject, cameras, "subject", where)
        world = generate_synthetic(self.clips_per_subject, self.config, self.motion_seed)
        meta = {
            "units": "m", "up_axis": "z", "fps": self.config.fps, "generator": asdict(self.config),
            "motion_seed": self.motion_seed,
            "cameras": f"Human3.6M cameras of the subject of the same name in {self.source_camera_file.name}",
        }
        write_pose_file(self.path_3d, "positions_3d", world, meta)
        write_2d_files(self.root, "synthetic", world, cameras, self.noise_config, self.noise_seed)
