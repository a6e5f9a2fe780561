"""The training augmentation on dataset rows (docs/method.md#augmentation): each training row is replaced by
an augmented copy with probability ``augment.p``, the number of rows per epoch unchanged.

An augmented row starts from the row's world-frame 3D; the pose transforms (:mod:`drpose.data.augment`)
apply in this order: the legs of another training row (``body_halves``), bone directions perturbed within
the training split's range (``bone_direction``), bone lengths scaled per clip (``bone_length``), then the pose
is moved vertically so its lowest joint is as high as in the row, turned about the vertical through the root
(``yaw``) and tilted (``tilt``). It is seen through the row's own camera, optionally nearer or further along
the ray through the root (``distance``), and projected exactly (the Human3.6M camera model that made the
benchmark's 2D); with a detector-like 2D input, fresh errors of the 2D file's own model are added
(``detector_errors``). A mirrored row (flip augmentation) gets its own draw and is mirrored last.

Randomness: row i of epoch e draws from ``default_rng([epoch_seed(seed, e), 0, i])``, the bone scales of a
clip c from ``default_rng([epoch_seed(seed, e), 1, c])`` (:func:`drpose.seeds.epoch_seed`): every draw is
made whichever parts are on, so one epoch's rows depend on (seed, epoch, row) only and a resumed run sees
the same augmented rows as an uninterrupted one.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
import torch

from drpose.data import augment as T
from drpose.data.dataset import PoseArrays
from drpose.data.detector_noise import DetectorNoiseConfig, one_frame_noise
from drpose.data.validation import PoseDataError, config_from_mapping
from drpose.geometry.cameras import project_to_2d, world_to_camera
from drpose.geometry.skeleton import NUM_JOINTS, flip_pose
from drpose.seeds import epoch_seed

ROW_STREAM, CLIP_STREAM = 0, 1
# The rows' cached tensors (the frozen predictor's outputs) that an augmented row invalidates.
CACHED = ("initial", "y_bar", "y_bar_flipped")


@dataclass(frozen=True)
class BoneLength:
    enabled: bool = False
    range: float = 0.2  # each bone group's scale ~ U[1 - range, 1 + range], per clip, left/right alike


@dataclass(frozen=True)
class BoneDirection:
    enabled: bool = False
    std: float = 0.2  # Gaussian added to each axis of a bone's unit direction in its parent's frame
    percentiles: tuple[float, float] = (1.0, 99.0)  # the training split's range each axis is kept within


@dataclass(frozen=True)
class BodyHalves:
    enabled: bool = False


@dataclass(frozen=True)
class Yaw:
    enabled: bool = False
    max_deg: float = 180.0  # ~ U[-max, max] about the world's vertical through the root


@dataclass(frozen=True)
class Tilt:
    enabled: bool = False
    max_deg: float = 10.0  # ~ U[-max, max] about a horizontal axis of uniform heading through the root


@dataclass(frozen=True)
class Distance:
    enabled: bool = False
    range: tuple[float, float] = (0.8, 1.5)  # the root's distance from the camera times U[lo, hi]


@dataclass(frozen=True)
class DetectorErrors:
    enabled: bool = True  # fresh errors when the 2D input has a detector-error model
    spread: float = 1.0  # times the model's per-joint sigma_px (1.5: a mismatched detector)
    frame_correlation: float | None = None  # replaces the model's (only visible along a clip's frames)


STAGES = ("predictor", "refiner")  # the training stages (cli/train.py) an augmentation can be given to
PARTS = ("bone_length", "bone_direction", "body_halves", "yaw", "tilt", "distance")  # the pose and view switches


@dataclass(frozen=True)
class AugmentConfig:
    """The ``augment`` config group (conf/augment/): ``p``, the ``stages`` it applies to, one switch with its
    magnitude per part, and ``stage_parts``: for a stage named there, the enabled parts it keeps (the others
    are off in that stage only)."""

    p: float = 0.0
    stages: tuple[str, ...] = STAGES
    stage_parts: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    bone_length: BoneLength = field(default_factory=BoneLength)
    bone_direction: BoneDirection = field(default_factory=BoneDirection)
    body_halves: BodyHalves = field(default_factory=BodyHalves)
    yaw: Yaw = field(default_factory=Yaw)
    tilt: Tilt = field(default_factory=Tilt)
    distance: Distance = field(default_factory=Distance)
    detector_errors: DetectorErrors = field(default_factory=DetectorErrors)

    def __post_init__(self) -> None:
        if not 0.0 <= self.p <= 1.0:
            raise PoseDataError(f"augment.p: expected a probability in [0, 1], found {self.p}")
        if not self.stages or not set(self.stages) <= set(STAGES):
            raise PoseDataError(f"augment.stages: expected a non-empty list of {', '.join(STAGES)}, "
                                f"found {list(self.stages)}")
        for stage, kept in self.stage_parts.items():
            enabled = [part for part in PARTS if getattr(self, part).enabled]
            if stage not in self.stages:
                raise PoseDataError(f"augment.stage_parts.{stage}: {stage} is not in augment.stages {list(self.stages)}")
            if not set(kept) <= set(enabled):
                raise PoseDataError(f"augment.stage_parts.{stage}: expected some of the enabled parts {enabled}, "
                                    f"found {list(kept)}")
        checks = [
            (0.0 <= self.bone_length.range < 1.0, "bone_length.range", "in [0, 1)", self.bone_length.range),
            (self.bone_direction.std >= 0, "bone_direction.std", ">= 0", self.bone_direction.std),
            (0.0 <= self.bone_direction.percentiles[0] < self.bone_direction.percentiles[1] <= 100.0,
             "bone_direction.percentiles", "[low, high] with 0 <= low < high <= 100", self.bone_direction.percentiles),
            (0.0 < self.distance.range[0] <= self.distance.range[1], "distance.range", "[lo, hi] with 0 < lo <= hi",
             self.distance.range),
            (self.detector_errors.spread >= 0, "detector_errors.spread", ">= 0", self.detector_errors.spread),
        ]
        for ok, key, expected, found in checks:
            if not ok:
                raise PoseDataError(f"augment.{key}: expected {expected}, found {found}")

    def augments(self, stage: str | None) -> bool:
        """Whether the training rows of ``stage`` are augmented (None: a split used outside a training stage)."""
        return self.p > 0 and (stage is None or stage in self.stages)

    def for_stage(self, stage: str | None) -> AugmentConfig:
        """This config with the parts ``stage_parts`` leaves out of ``stage`` switched off (the draws stay the
        same: they are made whichever parts are on)."""
        if stage not in self.stage_parts:
            return self
        off = {part: replace(getattr(self, part), enabled=False) for part in PARTS if part not in self.stage_parts[stage]}
        return replace(self, stage_parts={}, **off)


def augment_config(values: Mapping[str, Any] | None) -> AugmentConfig:
    """An :class:`AugmentConfig` from the ``augment`` group (None: no augmentation)."""
    values = dict(values or {})
    top = ("p", "stages", "stage_parts")
    parts = {f.name: f.default_factory for f in fields(AugmentConfig) if f.name not in top}
    unknown = sorted(set(values) - set(parts) - set(top))
    if unknown:
        raise PoseDataError(f"augment: unknown key(s) {unknown}; expected p, stages, stage_parts and some of "
                            f"{sorted(parts)}")
    stages = values.get("stages", STAGES)
    if isinstance(stages, str) or not all(isinstance(s, str) for s in stages):
        raise PoseDataError(f"augment.stages: expected a list of {', '.join(STAGES)}, found {stages!r}")
    stage_parts = {k: v for k, v in dict(values.get("stage_parts") or {}).items() if v is not None}  # None: every part
    for stage, kept in stage_parts.items():
        if isinstance(kept, str) or not all(isinstance(k, str) for k in kept):
            raise PoseDataError(f"augment.stage_parts.{stage}: expected a list of parts ({', '.join(PARTS)}), "
                                f"found {kept!r}")
    built = {name: config_from_mapping(cls, values.get(name), f"augment.{name}") for name, cls in parts.items()}
    return AugmentConfig(p=float(values.get("p", 0.0)), stages=tuple(stages),
                         stage_parts={k: tuple(v) for k, v in stage_parts.items()}, **built)


@dataclass
class RowDraws:
    """The random numbers of the augmented rows of a batch, each (k, ...)."""

    yaw: np.ndarray  # (k,) in [-1, 1]
    tilt_heading: np.ndarray  # (k,) radians
    tilt: np.ndarray  # (k,) in [-1, 1]
    distance: np.ndarray  # (k,) in [0, 1]
    direction: np.ndarray  # (k, 17, 3) standard normal
    donor: np.ndarray  # (k,) a source row
    generators: list[np.random.Generator]  # what the 2D errors draw from, one per row


class RowAugmenter:
    """``PoseDataset.row_transform`` of a training split: (batch, dataset rows, epoch) -> the batch with each
    row replaced by an augmented copy with probability ``cfg.p`` and ``augmented`` (B,) marking them."""

    def __init__(self, arrays: PoseArrays, cfg: AugmentConfig, seed: int, error_model: Mapping[str, Any] | None,
                 exact_2d: bool) -> None:
        missing = [k for k in ("world", "cam_orientation", "cam_translation", "clip", "resolution")
                   if getattr(arrays, k) is None]
        if missing:
            raise PoseDataError(f"augment.p={cfg.p}: the training rows have no {missing} (this dataset's reader "
                                f"does not carry world-frame 3D and cameras); use augment=none")
        self.arrays, self.cfg, self.seed, self.n = arrays, cfg, int(seed), len(arrays)
        self.errors = self._error_model(cfg.detector_errors, error_model, exact_2d)
        self.low = self.high = None
        if cfg.bone_direction.enabled:  # the training split's range of every bone's direction in its parent's frame
            self.low, self.high = T.direction_range(arrays.world, cfg.bone_direction.percentiles)

    @staticmethod
    def _error_model(cfg: DetectorErrors, model: Mapping[str, Any] | None, exact_2d: bool) -> DetectorNoiseConfig | None:
        if not cfg.enabled or exact_2d:
            return None
        if model is None:
            raise PoseDataError("augment.detector_errors.enabled: the 2D input is neither exact (data.keypoints=gt) "
                                "nor lists its detector-error model (metadata.noise of the 2D file); set "
                                "augment.detector_errors.enabled=false to train augmented rows on exact 2D")
        base = config_from_mapping(DetectorNoiseConfig, model, "the 2D file's metadata.noise")
        rho = base.frame_correlation if cfg.frame_correlation is None else float(cfg.frame_correlation)
        return replace(base, sigma_px=tuple(s * cfg.spread for s in base.sigma_px), frame_correlation=rho)

    def _draws(self, rows: np.ndarray, base: int) -> tuple[np.ndarray, RowDraws]:
        """Which rows are augmented, and their draws (made in a fixed order whichever parts are on)."""
        gens = [np.random.default_rng([base, ROW_STREAM, int(r)]) for r in rows]
        chosen = np.array([g.random() < self.cfg.p for g in gens], dtype=bool)
        picked = [g for g, c in zip(gens, chosen) if c]
        values = [(g.uniform(-1, 1), g.uniform(0, 2 * np.pi), g.uniform(-1, 1), g.uniform(0, 1),
                   g.standard_normal((NUM_JOINTS, 3)), g.integers(self.n)) for g in picked]
        return chosen, RowDraws(*(np.asarray(c) for c in zip(*values)), generators=picked)

    def _clip_scales(self, clips: np.ndarray, base: int) -> np.ndarray:
        """Per-group bone scales (k, G) of each row's clip, one draw per clip."""
        r, groups = self.cfg.bone_length.range, len(T.BONE_GROUPS)
        table = {int(c): np.random.default_rng([base, CLIP_STREAM, int(c)]).uniform(1 - r, 1 + r, groups)
                 for c in np.unique(clips)}
        return np.stack([table[int(c)] for c in clips])

    def world_poses(self, src: np.ndarray, draws: RowDraws, base: int) -> np.ndarray:
        """The augmented world-frame poses (k, 17, 3) of source rows ``src`` (k,)."""
        cfg, original = self.cfg, self.arrays.world[src]
        world = original.copy()
        if cfg.body_halves.enabled:
            world = T.exchange_halves(world, self.arrays.world[draws.donor])
        if cfg.bone_direction.enabled:
            world = T.perturb_directions(world, cfg.bone_direction.std * draws.direction, self.low, self.high)
        if cfg.bone_length.enabled:
            world = T.scale_bones(world, self._clip_scales(self.arrays.clip[src], base))
        if cfg.body_halves.enabled or cfg.bone_direction.enabled or cfg.bone_length.enabled:
            world = T.keep_lowest_height(world, original)
        if cfg.yaw.enabled:
            world = T.rotate_about_root(world, T.yaw_matrix(np.deg2rad(cfg.yaw.max_deg) * draws.yaw))
        if cfg.tilt.enabled:
            tilt = T.tilt_matrix(draws.tilt_heading, np.deg2rad(cfg.tilt.max_deg) * draws.tilt)
            world = T.rotate_about_root(world, tilt)
        return world

    def rows(self, src: np.ndarray, draws: RowDraws, base: int) -> dict[str, np.ndarray]:
        """pose_2d (k, 17, 2) normalised, pose_3d (k, 17, 3) root-relative and root (k, 3) of augmented rows,
        camera frame, before any mirroring."""
        a = self.arrays
        xyz = world_to_camera(self.world_poses(src, draws, base), a.cam_orientation[src][:, None],
                              a.cam_translation[src][:, None])  # (k, 17, 3) camera frame
        root = xyz[:, 0]  # (k, 3)
        if self.cfg.distance.enabled:
            lo, hi = self.cfg.distance.range
            root = root * (lo + (hi - lo) * draws.distance)[:, None]
        pose_3d = xyz - xyz[:, :1]
        intrinsics = torch.from_numpy(a.camera[src].astype(np.float64))  # (k, 9) the rows' own cameras
        pose_2d = project_to_2d(torch.from_numpy(pose_3d + root[:, None]), intrinsics).numpy()  # (k, 17, 2)
        if self.errors is not None:
            w = a.resolution[src, 0, None, None].astype(np.float64)  # (k, 1, 1) image width, pixels
            offset = np.concatenate([np.ones_like(w), a.resolution[src, 1, None, None] / w], axis=-1)  # (k, 1, 2)
            px = (pose_2d + offset) * w / 2.0  # (k, 17, 2) pixels (geometry.cameras.image_coordinates per row)
            noisy = one_frame_noise(px, self.errors, draws.generators)  # (k, 17, 2) one frame's law, row by row
            pose_2d = noisy / w * 2.0 - offset
        return {"pose_2d": pose_2d, "pose_3d": pose_3d, "root": root}

    def __call__(self, batch: dict[str, torch.Tensor], rows: torch.Tensor, epoch: int) -> dict[str, torch.Tensor]:
        rows_np = rows.numpy()
        base = epoch_seed(self.seed, epoch)
        chosen, draws = self._draws(rows_np, base)
        batch["augmented"] = torch.from_numpy(chosen)
        if not chosen.any():
            return batch
        picked = torch.from_numpy(np.nonzero(chosen)[0])
        new = self.rows(rows_np[chosen] % self.n, draws, base)
        mirrored = torch.from_numpy(rows_np[chosen] >= self.n)
        for key, values in new.items():
            t = torch.from_numpy(values).to(batch[key].dtype)
            if key == "root":
                t[mirrored, 0] = -t[mirrored, 0]
            else:
                t[mirrored] = flip_pose(t[mirrored])
            batch[key][picked] = t
        for key in CACHED:  # stale for the new 2D: the module recomputes them (NaN if it does not)
            if key in batch:
                batch[key][picked] = float("nan")
        return batch
