"""The LightningModules from a resolved config: each config group becomes the part it describes, and the
config itself is handed over to be stored, so that every checkpoint describes itself."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from hydra.utils import instantiate

from drpose.diffusion.schedule import create_diffusion
from drpose.lit.common import CONDITIONS, LOSSES
from drpose.lit.drpose_module import DRPoseModule
from drpose.lit.predictor_module import PredictorModule
from drpose.models.registry import build_predictor, build_refiner

NO_REFINER = "none"
# Keys of a refiner config that are not constructor arguments.
REFINER_META_KEYS = ("name", "condition")


def predictor_from_cfg(pcfg: dict[str, Any]) -> torch.nn.Module:
    """Build the predictor named in a ``predictor`` config group (every key but ``name`` is an argument)."""
    return build_predictor(pcfg["name"], **{k: v for k, v in pcfg.items() if k != "name"})


def refiner_from_cfg(rcfg: dict[str, Any]) -> torch.nn.Module | None:
    """Build the refiner named in a ``refiner`` config group (None for ``refiner=none``)."""
    if rcfg["name"] == NO_REFINER:
        return None
    return build_refiner(rcfg["name"], **{k: v for k, v in rcfg.items() if k not in REFINER_META_KEYS})


def optimizer_from_cfg(ocfg: dict[str, Any]) -> Callable[..., torch.optim.Optimizer]:
    """The optimiser factory ``params -> optimiser`` of an ``optim`` config (``_target_`` with ``_partial_: true``;
    stored configs without one are upgraded in :mod:`drpose.checkpoints.stored`)."""
    return instantiate(ocfg)


def predictor_module(cfg: dict[str, Any]) -> PredictorModule:
    """Stage 1 from a resolved train config: ``predictor``, ``stages.predictor.loss`` and ``optim``."""
    return PredictorModule(predictor_from_cfg(cfg["predictor"]), LOSSES[cfg["stages"]["predictor"]["loss"]],
                           optimizer_from_cfg(cfg["optim"]), config=cfg)


def drpose_module(cfg: dict[str, Any], calibration: dict[str, Any] | None = None) -> DRPoseModule:
    """Stage 2 and evaluation from a resolved config (a train config, or a checkpoint's stored one through
    :class:`drpose.checkpoints.stored.StoredCheckpoint`): ``predictor``, ``refiner`` (and its ``condition``), ``diffusion``,
    ``stages.refiner`` (loss, validation H and K), ``optim``, ``sampler``; ``calibration`` is a checkpoint's."""
    stage = cfg["stages"]["refiner"]
    optim = cfg.get("optim")
    return DRPoseModule(
        predictor=predictor_from_cfg(cfg["predictor"]),
        refiner=refiner_from_cfg(cfg["refiner"]),
        diffusion=create_diffusion(**cfg["diffusion"]),
        loss=LOSSES[stage["loss"]],
        optimizer=None if optim is None else optimizer_from_cfg(optim),
        sampler=cfg["sampler"],
        condition=cfg["refiner"].get("condition", CONDITIONS[0]),  # refiner=none conditions nothing
        val_sampler={"H": stage.get("val_H", 1), "K": stage.get("val_K", 1)},
        calibration=calibration,
        config=cfg,
    )
