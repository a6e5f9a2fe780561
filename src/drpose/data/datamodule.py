"""Base LightningDataModule: subclasses only say how to load a split as :class:`PoseArrays`."""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any

import lightning as L
from torch.utils.data import DataLoader

from drpose.data.augment_rows import AugmentConfig, RowAugmenter, augment_config
from drpose.data.dataset import EpochShuffleSampler, PoseArrays, PoseDataset, collate_batch
from drpose.data.validation import PoseDataError
from drpose.data.windows import check_window

SPLITS = ("train", "val", "test")


def check_disjoint(train_subjects: Sequence[str], val_subjects: Sequence[str], test_subjects: Sequence[str]) -> None:
    """Each subject in one split, once: a PoseDataError naming the lists otherwise."""
    named = {"train_subjects": list(train_subjects), "val_subjects": list(val_subjects),
             "test_subjects": list(test_subjects)}
    for i, (a, sa) in enumerate(named.items()):
        if twice := sorted({x for x in sa if sa.count(x) > 1}):
            raise PoseDataError(f"data.{a} lists {twice} more than once")
        for b, sb in list(named.items())[i + 1:]:
            if shared := sorted(set(sa) & set(sb)):
                raise PoseDataError(f"data.{a} and data.{b} share {shared}: a subject belongs to one split")


class PoseDataModule(L.LightningDataModule):
    """Train (flip-augmented), val and test loaders over in-memory pose arrays.

    Subject lists ``train_subjects``, ``val_subjects`` and ``test_subjects`` have the same names for
    every dataset; ``stride`` keeps every n-th frame of each clip and ``limit`` caps a split's rows
    (evenly spaced, so a limited test set still covers every clip). ``augment`` (the ``augment`` config group,
    :mod:`drpose.data.augment_rows`) replaces training rows by augmented copies; validation and test rows
    are never augmented. ``window`` > 1 (odd) gives every sample the 2D of that many consecutive frames
    around it (``causal``: ending at it), for the DataModules whose ``supports_windows`` is true
    (:mod:`drpose.data.windows`).
    """

    # What the plain metric names of an evaluation average (drpose.evaluation.evaluator.PLAIN_AVERAGES): per-category
    # means, averaged ("groups", action-wise), unless a dataset's literature averages over frames.
    plain_average = "groups"
    # The frame rate of the split's clips (the smoothed baseline's One-Euro filter needs it); None: unknown.
    fps: float | None = None
    # Whether ``load_split`` honours ``self.window`` / ``self.causal`` (clips of consecutive frames).
    supports_windows = False

    def __init__(
        self,
        train_subjects: Sequence[str] = (),
        val_subjects: Sequence[str] = (),
        test_subjects: Sequence[str] = (),
        batch_size: int = 512,
        eval_batch_size: int | None = None,
        num_workers: int = 0,
        flip_train: bool = True,
        stride: int = 1,
        test_stride: int = 1,
        limit: int | None = None,
        seed: int = 1,
        augment: Mapping[str, Any] | None = None,
        window: int = 1,
        causal: bool = False,
    ) -> None:
        super().__init__()
        check_disjoint(train_subjects, val_subjects, test_subjects)
        self.window, self.causal = check_window(window, causal)
        if self.window > 1 and not self.supports_windows:
            raise PoseDataError(f"data.window={self.window}: {type(self).__name__} has no clips of consecutive "
                                "frames to take windows from; windows need data=cmu, h36m, synthetic or mocap "
                                "(or data.window=1)")
        self.train_subjects = list(train_subjects)
        self.val_subjects = list(val_subjects)
        self.test_subjects = list(test_subjects)
        self.batch_size = batch_size
        self.eval_batch_size = eval_batch_size or batch_size
        self.num_workers = num_workers
        self.flip_train = flip_train
        self.stride = stride
        self.test_stride = test_stride
        self.limit = limit
        self.seed = seed
        self.augment: AugmentConfig = augment_config(augment)
        self.training_stage: str | None = None  # set by train_stage(); None: the rows of any stage
        self.augmenters: dict[str | None, RowAugmenter] = {}  # per stage of augment.stage_parts (None: the others)
        if self.augment.p > 0 and self.window > 1:
            raise PoseDataError(f"augment.p={self.augment.p} with data.window={self.window}: the augmentation "
                                "replaces one frame's 2D, not a window's; use augment=none with a window")
        self.datasets: dict[str, PoseDataset] = {}

    @abstractmethod
    def load_split(self, split: str) -> PoseArrays:
        """All rows of ``split`` ('train', 'val' or 'test'), before ``limit`` is applied."""

    def augments_training(self) -> bool:
        """Whether training rows are augmented (``augment.p > 0``): the train split then needs its geometry."""
        return self.augment.p > 0

    def detector_error_model(self) -> Mapping[str, Any] | None:
        """The model of the 2D input's detector-like errors (DetectorNoiseConfig's fields), None if unknown."""
        return None

    def exact_2d(self) -> bool:
        """Whether the 2D input is the exact projection of the 3D (then augmented rows get no 2D errors)."""
        return False

    def has_split(self, split: str) -> bool:
        """Whether ``split`` is configured (a dataset may have no validation split)."""
        return split in SPLITS

    def split_arrays(self, split: str) -> PoseArrays:
        if self.limit is not None and self.limit < 1:
            raise ValueError(f"data.limit must be a positive number of rows (or null), got {self.limit}")
        arrays = self.load_split(split)
        if len(arrays) == 0:
            raise ValueError(f"{type(self).__name__}: the {split} split is empty after filtering")
        if self.limit is not None and len(arrays) > self.limit:
            import numpy as np

            rows = np.linspace(0, len(arrays) - 1, self.limit).round().astype(np.int64)
            arrays = arrays.subset(rows)
        return arrays

    def setup(self, stage: str | None = None) -> None:
        wanted = {"fit": ("train", "val"), "validate": ("val",), "test": ("test",), "predict": ("test",)}
        for split in wanted.get(stage, SPLITS) if stage else SPLITS:
            if self.has_split(split):
                self.dataset(split)

    def dataset(self, split: str) -> PoseDataset:
        if split not in self.datasets:
            ds = PoseDataset(self.split_arrays(split), flip=split == "train" and self.flip_train)
            if split == "train" and self.augments_training():  # the only split ever augmented
                if self.num_workers > 0:
                    raise PoseDataError(f"augment.p={self.augment.p} needs data.num_workers=0: the augmentation draws "
                                        f"per epoch in the main process (found data.num_workers={self.num_workers})")
                ds.row_transform = self._stage_transform(ds.arrays)
            self.datasets[split] = ds
        return self.datasets[split]

    def train_stage(self, stage: str) -> None:
        """The training stage about to run (cli/train.py): its training rows are augmented only if
        ``augment.stages`` names it, with the parts ``augment.stage_parts`` keeps for it; every stage's rows draw
        the same random numbers (seeded by seed, epoch and row)."""
        self.training_stage = stage
        if "train" in self.datasets and self.augments_training():
            self.datasets["train"].row_transform = self._stage_transform(self.datasets["train"].arrays)

    def _stage_transform(self, arrays: PoseArrays) -> RowAugmenter | None:
        """The transform of the training rows ``arrays`` in the current stage: its augmenter, or none."""
        if not self.augment.augments(self.training_stage):
            return None
        key = self.training_stage if self.training_stage in self.augment.stage_parts else None  # None: every part
        if key not in self.augmenters:
            self.augmenters[key] = RowAugmenter(arrays, self.augment.for_stage(key), self.seed,
                                                self.detector_error_model(), exact_2d=self.exact_2d())
        return self.augmenters[key]

    def _loader(self, split: str, shuffle: bool, batch_size: int) -> DataLoader:
        ds = self.dataset(split)
        sampler = EpochShuffleSampler(len(ds), self.seed, on_epoch=ds.set_epoch) if shuffle else None
        return DataLoader(
            ds, batch_size=batch_size, sampler=sampler, collate_fn=collate_batch,
            num_workers=self.num_workers, persistent_workers=self.num_workers > 0,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", True, self.batch_size)

    def val_dataloader(self) -> DataLoader | list:
        if not self.has_split("val"):
            return []
        return self._loader("val", False, self.eval_batch_size)

    def test_dataloader(self) -> DataLoader:
        return self.evaluation_loader("test")

    def evaluation_loader(self, split: str = "test") -> DataLoader:
        """The loader of an evaluated split: test, or val (``eval.py eval.split=val``, the calibration fit)."""
        return self._loader(split, False, self.eval_batch_size)

    def evaluation_dataset(self, split: str = "test") -> PoseDataset:
        """The dataset :meth:`evaluation_loader` serves for ``split``."""
        return self.dataset(split)

    def cache_predictions(self, predict, splits: Sequence[str] = ("train", "val"), inputs: str = "pose_2d") -> None:
        """Per-row caches of the frozen predictor in each configured split of ``splits``:
        ``predict(pose_2d (N, 17, 2))`` (``inputs="pose_2d_window"``: the rows' windows (N, T, 17, 2), a slice
        at a time) gives, for each name, (its value for every recorded row, its value for that row's mirrored
        copy) (:meth:`drpose.data.dataset.PoseDataset.cache_predictions`)."""
        for split in [s for s in splits if self.has_split(s)]:
            self.dataset(split).cache_predictions(predict, inputs)
