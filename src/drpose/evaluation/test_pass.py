"""One Lightning test pass of a module over a split, scored by :class:`~drpose.evaluation.callback.PoseEvaluation`:
what every evaluation runs (eval.py, train.py's final test, the calibration fit)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import lightning as L
from omegaconf import DictConfig

from drpose.evaluation.callback import PoseEvaluation
from drpose.lit.trainer import build_trainer


def evaluation_pass(module: Any, datamodule: L.LightningDataModule, cfg: DictConfig, run_dir: Path, split: str,
                    sampler: dict[str, Any], figures: int = 0, loggers: list[Any] | None = None) -> tuple[PoseEvaluation, L.Trainer]:
    """One Lightning test pass of ``module`` over ``datamodule``'s ``split`` under ``sampler`` (refine's keywords,
    ``return_steps`` for every step's curve), scored by :class:`~drpose.evaluation.callback.PoseEvaluation`
    (``figures`` pose figures into ``run_dir/figures``). ``module`` is left as it is (the pass runs
    ``module.with_sampler(sampler)``). Returns the evaluation (``.results``, ``.evaluator``) and the trainer."""
    loggers = list(loggers or [])
    evaluation = PoseEvaluation(datamodule, split, figures=figures, folder=Path(run_dir) / "figures", loggers=loggers)
    trainer = build_trainer(cfg, run_dir, callbacks=[evaluation], max_epochs=1, loggers=loggers)
    trainer.test(module.with_sampler(sampler), dataloaders=datamodule.evaluation_loader(split), verbose=False)
    return evaluation, trainer
