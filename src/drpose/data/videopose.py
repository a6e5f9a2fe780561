"""The VideoPose3D file layout as rows, and the DataModule built on it (docs/method.md#human36m-data).

The files (:mod:`drpose.data.videopose_files`): ``positions_3d`` = {subject: {action: (N, 32|17, 3) world}}
and ``positions_2d`` = {subject: {action: [cameras x (N, 17, 2) pixels]}}. Each (subject, action, camera) becomes
rows of :class:`~drpose.data.dataset.PoseArrays`: 3D in the camera frame, metres, root-relative, with the
camera-frame root kept as the trajectory; 2D normalised with that camera's resolution.

Frame counts: VideoPose3D's Human3.6M files disagree by a few frames on some clips (videos with extra
frames). Both sides are cut to the shorter length; a mismatch above :data:`MAX_LENGTH_MISMATCH` of the
longer one is an error.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drpose.data.datamodule import PoseDataModule
from drpose.data.dataset import PoseArrays
from drpose.data.validation import PoseDataError, check_pose_array, require_known
from drpose.data.videopose_files import VideoPoseFiles, action_category, load_videopose_files
from drpose.data.windows import check_window, concatenate_windows, sequence_windows
from drpose.geometry.calibration import load_cameras
from drpose.geometry.cameras import (
    Camera,
    normalize_screen_coordinates,
    world_to_camera,
)
from drpose.geometry.skeleton import H36M32_KEPT, NUM_JOINTS

MAX_LENGTH_MISMATCH = 0.05  # largest tolerated 2D/3D frame-count difference, share of the longer one
UNITS_TO_M = {"m": 1.0, "mm": 1e-3}

# The PoseArrays fields videopose_arrays adds with geometry=True.
GEOMETRY_KEYS = ("world", "cam_orientation", "cam_translation")

CameraSource = Mapping[str, Sequence[Camera]] | str | Path


def videopose_arrays(
    files: VideoPoseFiles,
    cameras: CameraSource,
    *,
    subjects: Sequence[str],
    units_to_m: float,
    actions: Sequence[str] | None = None,
    camera_ids: Sequence[int | str] | None = None,
    stride: int = 1,
    skip: Iterable[tuple[str, str]] = (),
    geometry: bool = False,
    window: int = 1,
    causal: bool = False,
) -> PoseArrays:
    """One row per kept frame and camera of each selected clip.

    ``cameras``: {subject: [Camera]} or a calibration JSON path (:func:`load_cameras`, centres in mm).
    ``units_to_m`` scales the 3D file to metres. ``actions`` keeps clips whose full name or category is
    listed; ``skip`` drops exact (subject, action) pairs; ``camera_ids`` picks cameras by index (int) or
    id (str); ``stride`` keeps frames 0, stride, 2*stride, ... of each clip. Rows are ordered by
    subject (as listed), clip (sorted by name), camera, frame, and numbered by clip (the running index of the
    selected (subject, action) clips), camera (index in the subject's list) and frame. ``action_names`` are
    the sorted categories of every clip in the 3D file, so action indices agree across splits. ``geometry``
    adds what the training augmentation needs (:class:`PoseArrays` ``world``, ``cam_orientation``,
    ``cam_translation``). ``window`` > 1 adds each row's window of 2D frames at the full frame rate
    (:mod:`drpose.data.windows`; ``causal``: the frames ending at the row's).
    """
    window, causal = check_window(window, causal)
    if stride < 1:
        raise PoseDataError(f"stride must be a positive integer, found {stride}")
    if not units_to_m > 0:
        raise PoseDataError(f"units_to_m must be positive, found {units_to_m}")
    skip = [(str(s), str(a)) for s, a in skip]
    if isinstance(cameras, (str, Path)):
        camera_file = str(cameras)
        cameras = load_cameras(cameras)
    else:
        camera_file = "the camera dict"
    subjects = list(subjects)
    require_known(subjects, files.positions_3d, "subject", f"{files.file_3d} (positions_3d)")
    require_known(subjects, files.positions_2d, "subject", f"{files.file_2d} (positions_2d)")
    require_known(subjects, cameras, "subject", f"camera file {camera_file}")
    clips = _select_clips(files, subjects, actions, skip)

    categories = files.categories()
    clip_index = 0
    chunks: list[dict[str, np.ndarray]] = []
    sequences: list[tuple[np.ndarray, np.ndarray]] = []  # (every frame's 2D, the kept rows' windows)
    for s_index, subject in enumerate(subjects):
        cams = list(cameras[subject])
        picks = _camera_indices(camera_ids, cams, subject, camera_file)
        for action in clips[subject]:
            where3 = f"{files.file_3d}: positions_3d[{subject!r}][{action!r}]"
            p3 = check_pose_array(files.positions_3d[subject][action], where3, (32, NUM_JOINTS), 3)
            if p3.shape[1] == 32:
                p3 = p3[:, list(H36M32_KEPT)]  # (N, 32, 3) -> (N, 17, 3)
            world = p3.astype(np.float64) * units_to_m  # (N, 17, 3) metres
            views = _views(files, subject, action, len(cams), camera_file)
            labels = {"action": categories.index(action_category(action)), "subject": s_index, "clip": clip_index}
            clip_index += 1
            for k in picks:
                where2 = f"{files.file_2d}: positions_2d[{subject!r}][{action!r}][{k}]"
                p2 = check_pose_array(views[k], where2, (NUM_JOINTS,), 2)
                n = _common_length(len(world), len(p2), files, subject, action, k)
                frames = np.arange(0, n, stride)  # (F,) the kept frames
                chunks.append(_camera_rows(world[frames], p2[frames], cams[k], {**labels, "view": k}, frames))
                if window > 1:
                    every = normalize_screen_coordinates(p2[:n].astype(np.float64), cams[k].res_w, cams[k].res_h)
                    sequences.append((every, sequence_windows(n, frames, window, causal)))  # (n, 17, 2), (F, T)
    if not chunks:
        raise PoseDataError(
            f"no clip of subjects {subjects} in {files.file_3d} is left after the filters "
            f"(actions={list(actions) if actions is not None else None}, {len(skip)} skipped clips)"
        )
    cat = {k: np.concatenate([c[k] for c in chunks]) if geometry or k not in GEOMETRY_KEYS else None
           for k in chunks[0]}
    return PoseArrays(
        pose_2d=cat["pose_2d"], pose_3d=cat["pose_3d"], root=cat["root"], camera=cat["camera"],
        action=cat["action"], subject=cat["subject"], action_names=categories,
        subject_names=subjects, resolution=cat["resolution"], clip=cat["clip"], view=cat["view"],
        frame=cat["frame"], windows=concatenate_windows(sequences, causal) if window > 1 else None,
        **{k: cat[k] for k in GEOMETRY_KEYS},
    )


def _select_clips(
    files: VideoPoseFiles, subjects: list[str], actions: Sequence[str] | None, skip: list[tuple[str, str]]
) -> dict[str, list[str]]:
    """Sorted clip names per subject after the ``actions`` filter and the ``skip`` pairs."""
    skip = set(skip)
    for subject, action in sorted(skip):
        if subject in subjects and action not in files.positions_3d[subject]:
            require_known([action], files.positions_3d[subject], "skipped action",
                          f"{files.file_3d} (positions_3d[{subject!r}])")
    clips = {s: [a for a in files.clips(s) if (s, a) not in skip] for s in subjects}
    if actions is None:
        return clips
    wanted = set(actions)
    for name in actions:
        if not any(name in (a, action_category(a)) for s in subjects for a in clips[s]):
            available = sorted({action_category(a) for s in subjects for a in clips[s]})
            raise PoseDataError(
                f"unknown action {name!r} in {files.file_3d} for subjects {subjects}: it matches no clip "
                f"name or category; available categories: {available}"
            )
    return {s: [a for a in c if a in wanted or action_category(a) in wanted] for s, c in clips.items()}


def _camera_indices(
    camera_ids: Sequence[int | str] | None, cams: list[Camera], subject: str, camera_file: str
) -> list[int]:
    """Positions in the subject's camera list: all, or those named by index or by camera id."""
    if camera_ids is None:
        return list(range(len(cams)))
    ids = [c.id for c in cams]
    picks = []
    for cid in camera_ids:
        if isinstance(cid, str) and cid in ids:
            picks.append(ids.index(cid))
        elif isinstance(cid, int) and 0 <= cid < len(cams):
            picks.append(cid)
        else:
            raise PoseDataError(
                f"unknown camera {cid!r} for subject {subject} in {camera_file}: use an index "
                f"0..{len(cams) - 1} or one of the ids {ids}"
            )
    return picks


def _views(files: VideoPoseFiles, subject: str, action: str, n_cams: int, camera_file: str) -> Sequence[Any]:
    """The per-camera 2D arrays of one clip; their number must match the subject's cameras."""
    clips_2d = files.positions_2d[subject]
    if action not in clips_2d:
        raise PoseDataError(
            f"{files.file_2d}: positions_2d[{subject!r}] has no action {action!r} "
            f"(it is in {files.file_3d}); 2D actions: {sorted(clips_2d)}"
        )
    views = clips_2d[action]
    if isinstance(views, np.ndarray) and views.dtype != object and views.ndim == 4:
        views = list(views)  # (cams, N, 17, 2) stored as one array
    sized = isinstance(views, (list, tuple)) or (isinstance(views, np.ndarray) and views.ndim > 0)
    if not sized or len(views) != n_cams:
        found = f"{len(views)} camera views" if sized else type(views).__name__
        raise PoseDataError(
            f"{files.file_2d}: positions_2d[{subject!r}][{action!r}] has {found}; expected a list of "
            f"{n_cams} (the cameras of {subject} in {camera_file})"
        )
    return views


def _common_length(n3: int, n2: int, files: VideoPoseFiles, subject: str, action: str, cam: int) -> int:
    """Frames kept for one clip and camera: the shorter count, if the two nearly agree."""
    if abs(n3 - n2) > MAX_LENGTH_MISMATCH * max(n3, n2):
        raise PoseDataError(
            f"frame counts disagree for subject {subject!r}, action {action!r}, camera {cam}: "
            f"{n3} frames in {files.file_3d}, {n2} in {files.file_2d} "
            f"(more than {MAX_LENGTH_MISMATCH:.0%} apart)"
        )
    return min(n3, n2)


def _camera_rows(world: np.ndarray, px: np.ndarray, cam: Camera, labels: dict[str, int],
                 frames: np.ndarray) -> dict[str, np.ndarray]:
    """Rows of one clip seen by one camera: world metres (F, 17, 3), pixels (F, 17, 2), frame numbers (F,)."""
    xyz = world_to_camera(world, cam.orientation, cam.translation)  # (F, 17, 3) camera frame
    root = xyz[:, 0]  # (F, 3) trajectory
    f = len(world)
    return {
        "pose_3d": (xyz - root[:, None]).astype(np.float32),  # root-relative
        "root": root.astype(np.float32),
        "pose_2d": normalize_screen_coordinates(px.astype(np.float64), cam.res_w, cam.res_h).astype(np.float32),
        "camera": np.broadcast_to(cam.intrinsic_vector(), (f, 9)),
        "action": np.full(f, labels["action"], dtype=np.int64),
        "subject": np.full(f, labels["subject"], dtype=np.int64),
        "clip": np.full(f, labels["clip"], dtype=np.int64),
        "view": np.full(f, labels["view"], dtype=np.int64),
        "frame": np.asarray(frames, dtype=np.int64),
        "resolution": np.broadcast_to(np.array([cam.res_w, cam.res_h], dtype=np.int64), (f, 2)),
        "world": world,
        "cam_orientation": np.broadcast_to(np.asarray(cam.orientation, dtype=np.float64), (f, 4)),
        "cam_translation": np.broadcast_to(np.asarray(cam.translation, dtype=np.float64), (f, 3)),
    }


def parse_skip_actions(entries: Iterable[str]) -> list[tuple[str, str]]:
    """``["S11/Directions"]`` -> ``[("S11", "Directions")]`` (the action may contain spaces)."""
    pairs = []
    for entry in entries:
        subject, sep, action = str(entry).partition("/")
        if not sep or not subject or not action:
            raise PoseDataError(f"skip_actions entry {entry!r}: expected 'Subject/Action', e.g. 'S11/Directions'")
        pairs.append((subject, action))
    return pairs


class VideoPoseDataModule(PoseDataModule):
    """DataModule over a VideoPose3D file pair under ``root``.

    Validation: with ``val_subjects`` set, those subjects; otherwise, with ``val_clip_every = n > 0``,
    the n-th, 2n-th, ... clip (sorted by name, skipped clips left out) of each training subject is
    held out of training and forms the validation split (:meth:`held_out_clips` lists them); with
    ``n = 0`` there is no validation split. Train uses ``stride``, val and test ``test_stride``; windows
    (``window``, ``causal``) always hold consecutive frames at the file's rate.
    """

    supports_windows = True

    def __init__(
        self,
        root: str | Path,
        file_3d: str,
        file_2d: str,
        keypoints: str,
        camera_file: str | Path,
        units: str = "m",
        skip_actions: Sequence[str] = (),
        val_clip_every: int = 0,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        if units not in UNITS_TO_M:
            raise PoseDataError(f"data.units: expected one of {sorted(UNITS_TO_M)}, found {units!r}")
        if val_clip_every < 0:
            raise PoseDataError(f"data.val_clip_every: expected an integer >= 0, found {val_clip_every}")
        self.root = Path(root)
        self.keypoints = keypoints
        self.path_3d = self.root / file_3d
        self.path_2d = self.root / file_2d.format(keypoints=keypoints)
        self.camera_path = self.root / camera_file
        self.units = units
        self.skip = parse_skip_actions(skip_actions)
        self.val_clip_every = int(val_clip_every)
        self._files: VideoPoseFiles | None = None

    def ensure_files(self) -> None:
        """Hook run once before reading: subclasses that generate their files do it here."""

    def files(self) -> VideoPoseFiles:
        """Both files, read once (after :meth:`ensure_files`)."""
        if self._files is None:
            self.ensure_files()
            if not self.path_2d.is_file():
                raise FileNotFoundError(
                    f"2D keypoint file not found: {self.path_2d} (data.keypoints={self.keypoints!r})"
                )
            self._files = load_videopose_files(self.path_3d, self.path_2d)
        return self._files

    def held_out_clips(self) -> dict[str, list[str]]:
        """{training subject: clips held out as validation} (empty when ``val_subjects`` is set)."""
        if self.val_subjects or self.val_clip_every == 0:
            return {}
        n = self.val_clip_every
        skip = set(self.skip)
        held = {}
        for subject in self.train_subjects:
            clips = [a for a in self.files().clips(subject) if (subject, a) not in skip]
            held[subject] = clips[n - 1 :: n]
        return held

    def has_split(self, split: str) -> bool:
        if split == "val":
            return bool(self.val_subjects) or self.val_clip_every > 0
        return super().has_split(split)

    def load_split(self, split: str) -> PoseArrays:
        """Rows of 'train', 'val' or 'test' (see the class docstring for the validation rule).

        Only the split's own subjects must be in the files: the test split never reads the training
        subjects (a folder with only the test subjects evaluates)."""
        held = [] if split == "test" else [(s, a) for s, clips in self.held_out_clips().items() for a in clips]
        if split == "train":
            subjects, skip, stride = self.train_subjects, self.skip + held, self.stride
        elif split == "test":
            subjects, skip, stride = self.test_subjects, self.skip, self.test_stride
        elif split == "val" and self.val_subjects:
            subjects, skip, stride = self.val_subjects, self.skip, self.test_stride
        elif split == "val" and self.val_clip_every > 0:
            if not held:
                raise PoseDataError(
                    f"data.val_clip_every={self.val_clip_every} holds out no clip: every training subject "
                    f"has fewer clips; lower it or set data.val_subjects"
                )
            # Everything of the training subjects except the held-out clips is skipped.
            kept = set(held)
            others = [(s, a) for s in self.train_subjects for a in self.files().clips(s) if (s, a) not in kept]
            subjects, skip, stride = self.train_subjects, self.skip + others, self.test_stride
        elif split == "val":
            raise PoseDataError(
                f"{type(self).__name__}: no validation split: set data.val_subjects or data.val_clip_every > 0"
            )
        else:
            raise PoseDataError(f"unknown split {split!r}; expected 'train', 'val' or 'test'")
        if not subjects:
            raise PoseDataError(f"{type(self).__name__}: no subjects configured for the {split} split")
        return videopose_arrays(
            self.files(), self.camera_path, subjects=subjects, units_to_m=UNITS_TO_M[self.units],
            stride=stride, skip=skip, geometry=split == "train" and self.augments_training(),
            window=self.window, causal=self.causal,
        )

    def detector_error_model(self) -> Mapping[str, Any] | None:
        """The 2D file's own model of its detector-like errors (``metadata.noise``), None if it lists none."""
        meta = self.files().metadata_2d
        return meta.get("noise") if isinstance(meta, Mapping) else None

    def exact_2d(self) -> bool:
        return self.keypoints == "gt"
