"""What a drpose checkpoint holds, read once per command: the file's dict checked (:mod:`.trust`), its stored
config in today's keys, its weights, its calibration and its record of the kept epochs.

Old formats are upgraded here, on the stored dict and in this one place, before anything is built from it
(:func:`upgrade`). Each rule names the version of the format it mends:

- the stage-1 settings under ``predictor`` (``predictor.ckpt``, ``predictor.loss``) move to ``stages.predictor``;
- ``sampler.sampler`` is ``sampler.method``;
- an ``optim`` without ``_target_`` (before the optimiser was named) is :data:`OPTIM_OF_OLD_CHECKPOINTS`;
- a ``refiner`` without ``condition`` (before the choice existed) was trained with
  :data:`CONDITION_OF_OLD_CHECKPOINTS`;
- a calibration entry without ``spread`` (before the spread was recorded) scaled :data:`SPREAD_OF_OLD_ENTRIES`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from drpose.checkpoints.files import load_checkpoint, resolve_checkpoint
from drpose.checkpoints.trust import check_targets
from drpose.errors import UserError

OPTIM_OF_OLD_CHECKPOINTS = {"_target_": "drpose.lit.common.PublishedAdam", "_partial_": True}
CONDITION_OF_OLD_CHECKPOINTS = "flip_mean"
SPREAD_OF_OLD_ENTRIES = "hypotheses"
KINDS = ("drpose", "predictor")


def stored_config(cfg: DictConfig) -> dict[str, Any]:
    """A run's resolved config as plain containers, without Hydra's own node: what every checkpoint stores."""
    out = OmegaConf.to_container(cfg, resolve=True)
    out.pop("hydra", None)
    return out


def upgrade_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """A copy of a stored config in today's keys (the config rules of the module docstring)."""
    predictor = dict(cfg["predictor"])
    moved = {k: predictor.pop(k) for k in ("ckpt", "loss") if k in predictor}
    stages = dict(cfg.get("stages") or {})
    stages["predictor"] = {**moved, **(stages.get("predictor") or {})}  # a stored stages value wins
    out = {**cfg, "predictor": predictor, "stages": stages}
    sampler = dict(cfg.get("sampler") or {})
    if "sampler" in sampler:
        sampler.setdefault("method", sampler.pop("sampler"))
        out["sampler"] = sampler
    if isinstance(cfg.get("optim"), dict) and "_target_" not in cfg["optim"]:
        out["optim"] = {**OPTIM_OF_OLD_CHECKPOINTS, **cfg["optim"]}
    if isinstance(cfg.get("refiner"), dict) and "condition" not in cfg["refiner"]:
        out["refiner"] = {**cfg["refiner"], "condition": CONDITION_OF_OLD_CHECKPOINTS}
    return out


def upgrade_calibration(calibration: dict[str, Any] | None) -> dict[str, Any] | None:
    """A copy of a stored calibration with every entry's ``spread`` named."""
    if not calibration:
        return calibration
    return {k: {"spread": SPREAD_OF_OLD_ENTRIES, **entry} if isinstance(entry, dict) else entry
            for k, entry in calibration.items()}


@dataclass(frozen=True)
class StoredCheckpoint:
    """A checkpoint file read once: ``raw`` is the file's dict as loaded (written back by the sidecar and
    calibration helpers), ``cfg`` its stored config upgraded, ``kind`` predictor | drpose."""

    path: Path
    raw: dict[str, Any]
    cfg: dict[str, Any]
    kind: str

    @property
    def state_dict(self) -> dict[str, torch.Tensor]:
        return self.raw["state_dict"]

    @property
    def calibration(self) -> dict[str, Any] | None:
        return upgrade_calibration(self.raw.get("calibration"))


def read_stored(raw: Any, path: Path) -> StoredCheckpoint:
    """A checkpoint's dict checked and upgraded: a drpose checkpoint (exported or Lightning) with a stored
    config that names only drpose classes (:func:`drpose.checkpoints.trust.check_targets`)."""
    if not isinstance(raw, dict) or not isinstance(raw.get("state_dict"), dict):
        raise UserError(f"{path} is not a drpose checkpoint: expected a dict with a 'state_dict' of tensors")
    check_targets(raw, path)  # before anything is built from the stored config
    hparams = raw.get("hyper_parameters")
    cfg = raw.get("cfg") or (hparams.get("cfg") if isinstance(hparams, dict) else None)
    if not isinstance(cfg, dict) or not isinstance(cfg.get("predictor"), dict):
        raise UserError(f"{path} is not a drpose checkpoint: it holds no resolved config ('cfg')")
    kind = raw.get("kind") or (hparams.get("kind") if isinstance(hparams, dict) else None) or "drpose"
    if kind not in KINDS:
        raise UserError(f"{path}: checkpoint kind {kind!r} is not one of {list(KINDS)}")
    try:
        upgraded = upgrade_config(cfg)
    except (KeyError, TypeError, AttributeError, ValueError) as err:
        raise UserError(f"checkpoint {path}: its stored config cannot be read ({type(err).__name__}: {err})") from err
    return StoredCheckpoint(Path(path), raw, upgraded, kind)


def read_checkpoint(path: str | Path) -> StoredCheckpoint:
    """The checkpoint a user named (a file, or a run folder: :func:`resolve_checkpoint`), read once."""
    file = resolve_checkpoint(path)
    return read_stored(load_checkpoint(file), file)
