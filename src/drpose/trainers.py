"""The Lightning side of the entry points: trainers and loggers from the config, and the test pass that
every evaluation runs (eval.py, train.py's final test, the calibration fit)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import lightning as L
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from drpose.callbacks.evaluation import PoseEvaluation
from drpose.checkpoint import AtomicCheckpointIO


def is_multirun() -> bool:
    try:
        return HydraConfig.get().mode.name == "MULTIRUN"
    except ValueError:
        return False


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


def evaluation_pass(module: Any, datamodule: L.LightningDataModule, cfg: DictConfig, run_dir: Path, split: str,
              sampler: dict[str, Any], figures: int = 0, loggers: list[Any] | None = None) -> tuple[PoseEvaluation, L.Trainer]:
    """One Lightning test pass of ``module`` over ``datamodule``'s ``split`` under ``sampler`` (refine's keywords,
    ``return_steps`` for every step's curve), scored by :class:`~drpose.callbacks.evaluation.PoseEvaluation`
    (``figures`` pose figures into ``run_dir/figures``). ``module`` is left as it is (the pass runs
    ``module.with_sampler(sampler)``). Returns the evaluation (``.results``, ``.evaluator``) and the trainer."""
    loggers = list(loggers or [])
    evaluation = PoseEvaluation(datamodule, split, figures=figures, folder=Path(run_dir) / "figures", loggers=loggers)
    trainer = build_trainer(cfg, run_dir, callbacks=[evaluation], max_epochs=1, loggers=loggers)
    trainer.test(module.with_sampler(sampler), dataloaders=datamodule.evaluation_loader(split), verbose=False)
    return evaluation, trainer
