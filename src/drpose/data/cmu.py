"""The CMU motion-capture benchmark in the VideoPose3D layout (``data/cmu/README.md``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from drpose.data.videopose import VideoPoseDataModule
from drpose.protocols import CMU_TEST_SUBJECTS, CMU_TRAIN_SUBJECTS


class CMUDataModule(VideoPoseDataModule):
    """CMU mocap seen by the Human3.6M cameras: 3D in mm, ``keypoints`` = ``detector`` or ``gt``.

    The README's split (:mod:`drpose.protocols`): train CMU35 CMU49 CMU02-cc CMU05-cc CMU06-cc, test CMU01
    CMU11 CMU01-cc (unseen people and motions). Validation: ``val_subjects`` when set (the recipe
    ``experiment=cmu`` holds out CMU49 whole and trains on the other four, :data:`drpose.protocols.CMU_VAL_SUBJECTS`),
    otherwise every ``val_clip_every``-th clip (by name) of each training subject, held out of training: the
    default 6 holds out 9 of the 71 training clips, 11% of the frames (CMU35: Run 35_22, Walk 35_02, 35_08,
    35_14, 35_31; CMU02-cc: Swordplay 02_08; CMU05-cc: Dance 05_11; CMU06-cc: Dribble 06_07, 06_14; CMU49 has
    3 clips and gives none). Never select or tune on the test subjects.
    """

    fps = 50.0  # the benchmark's files are at 50 fps (their README)

    def __init__(
        self,
        root: str | Path,
        file_3d: str = "data_3d_cmu.npz",
        file_2d: str = "data_2d_cmu_{keypoints}.npz",
        keypoints: str = "detector",
        camera_file: str | Path = "cameras.json",
        units: str = "mm",
        skip_actions: Sequence[str] = (),
        val_clip_every: int = 6,
        train_subjects: Sequence[str] = CMU_TRAIN_SUBJECTS,
        test_subjects: Sequence[str] = CMU_TEST_SUBJECTS,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            root=root, file_3d=file_3d, file_2d=file_2d, keypoints=keypoints, camera_file=camera_file,
            units=units, skip_actions=skip_actions, val_clip_every=val_clip_every,
            train_subjects=train_subjects, test_subjects=test_subjects, **kwargs,
        )
