"""Human3.6M in the VideoPose3D layout (docs/method.md#human36m-data)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from drpose.data.videopose import VideoPoseDataModule
from drpose.geometry.calibration import packaged_h36m_cameras

# VideoPose3D's evaluation leaves this clip out (a corrupt video in the original release).
S11_DIRECTIONS = "S11/Directions"


class H36MDataModule(VideoPoseDataModule):
    """Human3.6M: train S1 S5 S6 S7 S8, test S9 S11, 3D in metres, CPN detections by default.

    ``keypoints`` picks ``data_2d_h36m_<keypoints>.npz``: ``gt``, ``cpn_ft_h36m_dbb`` or any other
    suffix. ``camera_file=None`` uses the public calibration carried in the package (the same values
    as the shared ``h36m_cameras.json``). ``skip_s11_directions`` drops S11 "Directions" as
    VideoPose3D does (it moves the test average by about 1 mm; say which setting a result used).
    Validation: every ``val_clip_every``-th clip (by name) of each training subject is held out; the
    default 10 holds out 3 of the 30 clips of each subject. ``val_clip_every=0`` trains on every clip
    as the paper does, and then there is no validation split.
    """

    fps = 50.0  # VideoPose3D's Human3.6M files are at 50 fps

    def __init__(
        self,
        root: str | Path,
        file_3d: str = "data_3d_h36m.npz",
        file_2d: str = "data_2d_h36m_{keypoints}.npz",
        keypoints: str = "cpn_ft_h36m_dbb",
        camera_file: str | Path | None = None,
        units: str = "m",
        skip_actions: Sequence[str] = (),
        skip_s11_directions: bool = True,
        val_clip_every: int = 10,
        train_subjects: Sequence[str] = ("S1", "S5", "S6", "S7", "S8"),
        test_subjects: Sequence[str] = ("S9", "S11"),
        **kwargs: Any,
    ) -> None:
        skip = list(skip_actions)
        if skip_s11_directions and S11_DIRECTIONS not in skip:
            skip.append(S11_DIRECTIONS)
        super().__init__(
            root=root, file_3d=file_3d, file_2d=file_2d, keypoints=keypoints,
            camera_file=packaged_h36m_cameras() if camera_file is None else camera_file,
            units=units, skip_actions=skip, val_clip_every=val_clip_every,
            train_subjects=train_subjects, test_subjects=test_subjects, **kwargs,
        )
        self.skip_s11_directions = skip_s11_directions
