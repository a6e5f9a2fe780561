"""The entry points' plumbing: the resolved config they store, the test pass written to results files.

Checkpoint loading lives in :mod:`drpose.loading`, trainers, loggers and the Lightning test pass in
:mod:`drpose.trainers`; the entry points (and bench/, export/, predict.py) import them from here.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import lightning as L
from omegaconf import DictConfig, OmegaConf

from drpose.calibrate import uncertainty_results
from drpose.errors import UserError
from drpose.io import atomic_write_json, write_csv
from drpose.lit.drpose_module import DRPoseModule
from drpose.loading import load_drpose, load_state, module_cfg, upgrade_stored_cfg  # noqa: F401  (imported from here)
from drpose.provenance import provenance
from drpose.selection import read_selection
from drpose.stopping import check_stop, stop_results
from drpose.trainers import build_loggers, build_trainer, evaluation_pass, is_multirun  # noqa: F401  (imported from here)

log = logging.getLogger("drpose")
AVERAGING = {"groups": "plain keys: action-wise (mean of per-category means); *_framewise: mean over poses",
             "frames": "plain keys: mean over poses (frames); *_seqwise: mean of the per-sequence means; "
                       "*_framewise: mean over poses"}


def to_dict(cfg: DictConfig) -> dict[str, Any]:
    """Resolved config as plain containers, without Hydra's own node (stored in every checkpoint)."""
    out = OmegaConf.to_container(cfg, resolve=True)
    out.pop("hydra", None)
    return out


def run_test(module: DRPoseModule, datamodule: L.LightningDataModule, cfg: DictConfig, run_dir: Path,
             extra: dict[str, Any]) -> dict[str, Any]:
    """Evaluate the test split (or ``eval.split``) as eval.py does; write results.json, per_action.csv, figures.
    ``module`` and ``datamodule`` are left as they are: the pass runs ``module`` under ``cfg.sampler``."""
    split = str(cfg.eval.get("split", "test"))
    if split not in ("test", "val") or not datamodule.has_split(split):
        raise UserError(f"eval.split={split}: expected test, or val for a dataset with a validation split "
                         f"({type(datamodule).__name__} has val: {datamodule.has_split('val')})")
    sampler = OmegaConf.to_container(cfg.sampler, resolve=True)
    stop = check_stop(str(cfg.sampler.get("stop", "last")), split) if module.refiner is not None else "last"
    per_step = bool(cfg.eval.get("per_step", False)) or stop != "last"  # the stop choice reads the curves
    loggers = build_loggers(cfg, run_dir, "test")
    evaluation, trainer = evaluation_pass(module, datamodule, cfg, run_dir, split, {**sampler, "return_steps": per_step},
                                          figures=int(cfg.eval.get("figures", 0)), loggers=loggers)
    flat, table = evaluation.results
    flat.update(uncertainty_results(evaluation.evaluator, module.calibration, cfg, run_dir, loggers,
                                    extra.get("checkpoint"), trainer.is_global_zero))
    arrays = datamodule.evaluation_dataset(split).arrays
    results: dict[str, Any] = {
        **flat,
        "split": split,
        "H": int(cfg.sampler.H) if module.refiner is not None else None,
        "K": int(cfg.sampler.K) if module.refiner is not None else None,
        "n_samples": len(arrays),
        "n_actions": len(table),
        "averaging": AVERAGING[datamodule.plain_average],
        "reported_step": "last sampling step (no selection on the test set)",
        "oracle_keys": "oracle_* use the ground truth to pick hypotheses: upper bounds, not deployable",
        "selection": read_selection(extra["checkpoint"]),
        "provenance": provenance(datamodule),
        **extra,
    }
    if stop == "val":
        results["reported_step"] += "; val_stop/*: the step chosen on the validation split (sampler.stop=val)"
    if trainer.is_global_zero:
        results.update(stop_results(stop, results, extra["checkpoint"], sampler))
        atomic_write_json(run_dir / "results.json", results)
        write_csv(run_dir / "per_action.csv", table)
        for lg in loggers:
            lg.log_metrics({f"test/{k}": v for k, v in flat.items() if isinstance(v, float)})
            log_table(lg, table)
        log.info("results: %s", {k: round(v, 2) for k, v in flat.items() if isinstance(v, float) and k.endswith("mpjpe")})
    return results


def log_table(logger: Any, rows: list[dict[str, Any]]) -> None:
    """Per-action table to W&B (other loggers get the flat metrics only)."""
    if rows and hasattr(logger, "log_table"):
        keys = list(dict.fromkeys(k for r in rows for k in r))
        logger.log_table("test/per_action", columns=keys, data=[[r.get(k) for k in keys] for r in rows])
