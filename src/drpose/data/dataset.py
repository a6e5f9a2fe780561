"""In-memory pose dataset with batched fetching and the flip augmentation (every frame also flipped).

Every DataModule in drpose produces :class:`PoseArrays`; :class:`PoseDataset` turns them into batches,
dicts of tensors with these keys (shapes for a batch of B):

- ``pose_2d`` (B, 17, 2) float32, normalised image coordinates (docs/method.md#human36m-data)
- ``pose_3d`` (B, 17, 3) float32, camera frame, metres, root-relative (joint 0 = 0)
- ``root`` (B, 3) float32, camera-frame root position in metres (the trajectory, used by JPMA)
- ``camera`` (B, 9) float32, camera vector (see :mod:`drpose.geometry.cameras`)
- ``action`` (B,) int64 index into ``PoseArrays.action_names`` (action *category*)
- ``subject`` (B,) int64 index into ``PoseArrays.subject_names``
- ``scene`` (B,) int64 index into ``PoseArrays.scene_names`` (3DHP; -1 elsewhere)
- ``index`` (B,) int64 row of the un-flipped sample (seeds the per-sample sampling noise)
- ``flipped`` (B,) bool
- ``clip``, ``view``, ``frame`` (B,) int64: the sample's clip (numbered within the split), camera (its index
  among the subject's cameras) and frame in the clip at the file's rate (-1 where a dataset has no order)
- ``pose_2d_window`` (B, T, 17, 2) float32, only with ``data.window=T`` > 1: the 2D of the T frames around
  the sample (causal: ending at it) from its own clip and camera (:mod:`drpose.data.windows`)
- any cached per-row tensors set with :meth:`PoseDataset.cache_predictions` (e.g. ``initial`` (B, 17, 3))
- ``augmented`` (B,) bool, only in a split with a ``row_transform`` (the training augmentation,
  :mod:`drpose.data.augment_rows`): rows replaced by an augmented copy, whose cached tensors are NaN
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from torch.utils.data import Dataset

from drpose.data.validation import PoseDataError
from drpose.data.windows import FrameWindows, WindowView
from drpose.geometry.cameras import flip_camera
from drpose.geometry.skeleton import NUM_JOINTS, flip_pose
from drpose.seeds import epoch_seed


@dataclass
class PoseArrays:
    """All samples of one split as flat arrays (one row per frame and camera)."""

    pose_2d: np.ndarray  # (N, 17, 2)
    pose_3d: np.ndarray  # (N, 17, 3)
    root: np.ndarray  # (N, 3)
    camera: np.ndarray  # (N, 9)
    action: np.ndarray  # (N,)
    subject: np.ndarray  # (N,)
    action_names: list[str]
    subject_names: list[str]
    scene: np.ndarray | None = None  # (N,)
    scene_names: list[str] = field(default_factory=list)
    resolution: np.ndarray | None = None  # (N, 2) image width, height in pixels
    clip: np.ndarray | None = None  # (N,) clip (subject, action) within the split, -1 = unknown
    view: np.ndarray | None = None  # (N,) camera within the subject's cameras, -1 = unknown
    frame: np.ndarray | None = None  # (N,) frame in the clip at the file's rate, -1 = unknown
    windows: FrameWindows | None = None  # with data.window > 1: each row's window of 2D frames
    # What the training augmentation needs (drpose.data.augment_rows), set by readers that have it: the
    # world-frame 3D in metres and the camera's world-to-camera transform X_cam = q^-1 (X - t) (q its
    # camera-to-world quaternion (w, x, y, z), t its centre in metres).
    world: np.ndarray | None = None  # (N, 17, 3) float64
    cam_orientation: np.ndarray | None = None  # (N, 4)
    cam_translation: np.ndarray | None = None  # (N, 3)

    def __post_init__(self) -> None:
        n = len(self.pose_2d)
        expect = {
            "pose_2d": (n, NUM_JOINTS, 2), "pose_3d": (n, NUM_JOINTS, 3), "root": (n, 3),
            "camera": (n, 9), "action": (n,), "subject": (n,),
        }
        geometry = {"world": (n, NUM_JOINTS, 3), "cam_orientation": (n, 4), "cam_translation": (n, 3), "clip": (n,)}
        expect |= {k: shape for k, shape in geometry.items() if getattr(self, k) is not None}
        for name, shape in expect.items():
            got = getattr(self, name).shape
            if tuple(got) != shape:
                raise ValueError(f"PoseArrays.{name}: expected shape {shape}, got {tuple(got)}")
        for name in ("scene", "clip", "view", "frame"):
            if getattr(self, name) is None:
                setattr(self, name, np.full(n, -1, dtype=np.int64))
        if self.windows is not None and len(self.windows.rows) != n:
            raise ValueError(f"PoseArrays.windows: {len(self.windows.rows)} windows for {n} rows")

    def __len__(self) -> int:
        return len(self.pose_2d)

    def subset(self, rows: np.ndarray) -> "PoseArrays":
        """The rows given (index array or boolean mask), names kept."""
        pick = lambda a: None if a is None else a[rows]  # noqa: E731
        return PoseArrays(
            pose_2d=self.pose_2d[rows], pose_3d=self.pose_3d[rows], root=self.root[rows],
            camera=self.camera[rows], action=self.action[rows], subject=self.subject[rows],
            action_names=self.action_names, subject_names=self.subject_names,
            scene=pick(self.scene), scene_names=self.scene_names, resolution=pick(self.resolution),
            clip=pick(self.clip), view=pick(self.view), frame=pick(self.frame),
            windows=None if self.windows is None else self.windows.subset(rows),
            world=pick(self.world), cam_orientation=pick(self.cam_orientation),
            cam_translation=pick(self.cam_translation),
        )


class PoseDataset(Dataset):
    """Rows of :class:`PoseArrays`; with ``flip=True`` rows N..2N-1 are the mirrored copies."""

    def __init__(self, arrays: PoseArrays, flip: bool = False) -> None:
        self.arrays = arrays
        self.flip = flip
        self.n = len(arrays)
        t = lambda a, dt=torch.float32: torch.as_tensor(np.ascontiguousarray(a), dtype=dt)  # noqa: E731
        base = {
            "pose_2d": t(arrays.pose_2d), "pose_3d": t(arrays.pose_3d), "root": t(arrays.root),
            "camera": t(arrays.camera), "action": t(arrays.action, torch.int64),
            "subject": t(arrays.subject, torch.int64), "scene": t(arrays.scene, torch.int64),
            "index": torch.arange(self.n, dtype=torch.int64),
            "flipped": torch.zeros(self.n, dtype=torch.bool),
            "clip": t(arrays.clip, torch.int64), "view": t(arrays.view, torch.int64),
            "frame": t(arrays.frame, torch.int64),
        }
        # Windows are gathered per batch from the frames (M, 17, 2), then their mirrors (M..2M-1).
        self.frames_2d: torch.Tensor | None = None
        if arrays.windows is not None:
            frames = t(arrays.windows.frames_2d)  # (M, 17, 2)
            self.frames_2d = torch.cat([frames, flip_pose(frames)]) if flip else frames  # (M or 2M, 17, 2)
            base["window_rows"] = t(arrays.windows.rows, torch.int64)  # (N, T)
        if flip:
            mirrored = dict(base)
            mirrored["pose_2d"] = flip_pose(base["pose_2d"])
            mirrored["pose_3d"] = flip_pose(base["pose_3d"])
            root = base["root"].clone()
            root[:, 0] = -root[:, 0]
            mirrored["root"] = root
            mirrored["camera"] = flip_camera(base["camera"])
            mirrored["flipped"] = torch.ones(self.n, dtype=torch.bool)
            if "window_rows" in base:
                mirrored["window_rows"] = base["window_rows"] + len(arrays.windows.frames_2d)
            base = {k: torch.cat([base[k], mirrored[k]]) for k in base}
        self.tensors = base
        # The training augmentation's hook: (batch, dataset rows (B,), epoch) -> batch, set by the DataModule.
        self.row_transform: Callable[[dict[str, torch.Tensor], torch.Tensor, int], dict[str, torch.Tensor]] | None = None
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """The epoch the row transform draws for (the training sampler forwards Lightning's set_epoch)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.tensors["index"])

    def set_cache(self, name: str, values: torch.Tensor) -> None:
        """Attach a per-row tensor (e.g. the frozen predictor's outputs) returned with every batch."""
        if len(values) != len(self):
            raise ValueError(f"cache '{name}' has {len(values)} rows for a dataset of {len(self)}")
        self.tensors[name] = values

    def cache_predictions(self, predict: Callable[[torch.Tensor], dict[str, tuple[torch.Tensor, torch.Tensor]]],
                          inputs: str = "pose_2d") -> None:
        """Fill the per-row caches from ``predict(pose_2d (N, 17, 2))`` on the recorded rows, which gives for
        each name (its value for every row, its value for that row's mirrored copy): rows N..2N-1 of a
        flip-augmented dataset get the second. ``inputs="pose_2d_window"`` passes the rows' windows instead,
        gathered a slice at a time (:class:`~drpose.data.windows.WindowView`)."""
        if inputs == "pose_2d_window":
            if self.frames_2d is None:
                raise PoseDataError("a temporal predictor needs windows of frames: set data.window")
            rows = WindowView(self.frames_2d, self.tensors["window_rows"][: self.n])  # (N, T, 17, 2) lazily
        elif inputs == "pose_2d":
            rows = self.tensors["pose_2d"][: self.n]  # (N, 17, 2)
        else:
            raise ValueError(f"cache_predictions: inputs must be 'pose_2d' or 'pose_2d_window', got {inputs!r}")
        for name, (recorded, mirrored) in predict(rows).items():
            self.set_cache(name, torch.cat([recorded, mirrored]) if self.flip else recorded)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return {k: v[0] for k, v in self.__getitems__([i]).items()}

    def __getitems__(self, rows: list[int]) -> dict[str, torch.Tensor]:
        idx = torch.as_tensor(rows, dtype=torch.int64)
        batch = {k: v.index_select(0, idx) for k, v in self.tensors.items()}
        if "window_rows" in batch:
            batch["pose_2d_window"] = self.frames_2d[batch.pop("window_rows")]  # (B, T, 17, 2)
        return batch if self.row_transform is None else self.row_transform(batch, idx, self.epoch)


def collate_batch(batch: dict[str, torch.Tensor] | list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """Collate for DataLoader: ``__getitems__`` already returns a batch; fall back to stacking dicts."""
    if isinstance(batch, dict):
        return batch
    return {k: torch.stack([b[k] for b in batch]) for k in batch[0]}


class EpochShuffleSampler(torch.utils.data.Sampler[int]):
    """Random order that depends only on (seed, epoch): resumed runs see the same batches."""

    def __init__(self, n: int, seed: int = 0, on_epoch: Callable[[int], None] | None = None) -> None:
        self.n, self.seed, self.epoch, self.on_epoch = n, int(seed), 0, on_epoch

    def set_epoch(self, epoch: int) -> None:  # Lightning calls this before every epoch
        self.epoch = int(epoch)
        if self.on_epoch is not None:
            self.on_epoch(self.epoch)

    def __len__(self) -> int:
        return self.n

    def __iter__(self):
        g = torch.Generator().manual_seed(epoch_seed(self.seed, self.epoch))
        return iter(torch.randperm(self.n, generator=g).tolist())
