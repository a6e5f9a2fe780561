"""The Lightning Trainer and its loggers from the config (``trainer`` and ``logger`` groups), for both
training stages and every test pass."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import lightning as L
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from drpose.checkpoints.files import AtomicCheckpointIO


def is_multirun() -> bool:
    """Whether this runs as one job of a Hydra multirun (``-m``)."""
    try:
        mode = HydraConfig.get().mode
    except ValueError:  # no Hydra run (a plain call)
        return False
    return mode is not None and mode.name == "MULTIRUN"


def build_loggers(cfg: DictConfig, run_dir: Path, stage: str) -> list[Any]:
    """Instantiate the ``logger`` group for one stage (``predictor``, ``refiner``, ``test``): file loggers
    write one version folder per stage; W&B runs of one sweep share a group (the sweep folder)."""
    loggers = []
    for name, lcfg in (cfg.get("logger") or {}).items():
        if lcfg is None or "_target_" not in lcfg:
            continue
        if "version" in lcfg:
            lcfg = OmegaConf.merge(lcfg, {"version": stage})
        if name == "wandb" and lcfg.get("name") is None:
            lcfg = OmegaConf.merge(lcfg, {"name": f"{Path(run_dir).name}-{stage}"})
        if name == "wandb" and lcfg.get("group") is None and is_multirun():
            lcfg = OmegaConf.merge(lcfg, {"group": Path(HydraConfig.get().sweep.dir).name})
        loggers.append(instantiate(lcfg))
    return loggers


def build_trainer(cfg: DictConfig, run_dir: Path, callbacks: list[Any], max_epochs: int, loggers=None, **kw: Any) -> L.Trainer:
    """A Lightning Trainer from the ``trainer`` group, with atomic/safe checkpoint IO and rich progress bars."""
    if cfg.trainer.get("enable_progress_bar", True):
        from lightning.pytorch.callbacks import RichProgressBar

        callbacks = [*callbacks, RichProgressBar()]
    return instantiate(
        cfg.trainer, max_epochs=max_epochs, callbacks=callbacks, logger=loggers if loggers else False,
        default_root_dir=str(run_dir), plugins=[AtomicCheckpointIO()], **kw,
    )
