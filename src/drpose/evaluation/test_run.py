"""One evaluation of a module on the test split (or ``eval.split=val``), as eval.py and train.py's final test
run it: the test pass, the uncertainty, the stopping step, provenance, and the files ``results.json``,
``per_action.csv``, ``uncertainty.npz`` and the figures."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import lightning as L
from omegaconf import DictConfig

from drpose.checkpoints.calibration import entry_key, store_calibration
from drpose.checkpoints.selection import read_selection
from drpose.checkpoints.stored import StoredCheckpoint
from drpose.errors import UserError
from drpose.evaluation.provenance import provenance
from drpose.evaluation.smoothing_step import check_smooth, smooth_results
from drpose.evaluation.stopping_step import check_stop, stop_results
from drpose.evaluation.test_pass import evaluation_pass
from drpose.evaluation.uncertainty import uncertainty_report, write_uncertainty
from drpose.io import atomic_write_json, write_csv
from drpose.lit.common import check_refiner_windows, check_windows
from drpose.lit.drpose_module import DRPoseModule
from drpose.lit.trainer import build_loggers
from drpose.settings import EvalSettings

log = logging.getLogger("drpose")
AVERAGING = {"groups": "plain keys: action-wise (mean of per-category means); *_framewise: mean over poses",
             "frames": "plain keys: mean over poses (frames); *_seqwise: mean of the per-sequence means; "
                       "*_framewise: mean over poses"}


def run_test(module: DRPoseModule, datamodule: L.LightningDataModule, ckpt: StoredCheckpoint, settings: EvalSettings,
             cfg: DictConfig, run_dir: Path, extra: dict[str, Any]) -> dict[str, Any]:
    """Evaluate ``settings.split`` of ``datamodule`` with ``module`` (loaded from ``ckpt``) under
    ``settings.sampler``; write the run's files into ``run_dir`` (``cfg``: the trainer and logger groups).
    ``module`` and ``datamodule`` are left as they are; ``extra`` is added to results.json."""
    split, sampler = settings.split, settings.sampler
    if not datamodule.has_split(split):
        raise UserError(f"eval.split={split}: expected test, or val for a dataset with a validation split "
                        f"({type(datamodule).__name__} has val: {datamodule.has_split('val')})")
    window, causal = getattr(datamodule, "window", 1), getattr(datamodule, "causal", False)
    check_windows(module.predictor, window, causal)  # a model trained on other windows: one line, before the pass
    check_refiner_windows(module.refiner, window, causal)
    refined = module.refiner is not None
    stop = check_stop(sampler.stop, split) if refined else "last"
    check_smooth(settings.smooth, split)
    per_step = settings.per_step or stop != "last"  # the stop choice reads the curves
    loggers = build_loggers(cfg, run_dir, "test")
    evaluation, trainer = evaluation_pass(module, datamodule, cfg, run_dir, split,
                                          {**sampler.refine_kwargs(), "return_steps": per_step},
                                          figures=settings.figures, loggers=loggers)
    flat, table = evaluation.results
    uncertainty = uncertainty_report(evaluation.evaluator, module.calibration, settings, sampler)
    if uncertainty is not None:
        flat.update(uncertainty.keys)
    arrays = datamodule.evaluation_dataset(split).arrays
    results: dict[str, Any] = {
        **flat,
        "split": split,
        "H": sampler.H if refined else None,
        "K": sampler.K if refined else None,
        "n_samples": len(arrays),
        "n_actions": len(table),
        "averaging": AVERAGING[datamodule.plain_average],
        "reported_step": "last sampling step (no selection on the test set)",
        "oracle_keys": "oracle_* use the ground truth to pick hypotheses: upper bounds, not deployable",
        "selection": read_selection(ckpt.raw, ckpt.path),
        "models": models_of(ckpt, refined),
        "provenance": provenance(datamodule),
        "checkpoint": str(ckpt.path),
        **extra,
    }
    results.update(smooth_results(settings.smooth, evaluation.evaluator, ckpt, datamodule.fps,
                                  settings.smooth_causal, len(arrays), store=trainer.is_global_zero))
    if stop == "val":
        results["reported_step"] += "; val_stop/*: the step chosen on the validation split (sampler.stop=val)"
    if trainer.is_global_zero:
        results.update(stop_results(stop, results, ckpt, sampler.refine_kwargs()))
        if uncertainty is not None:
            write_uncertainty(uncertainty, run_dir, loggers, split)
            if uncertainty.fitted is not None:
                results["uncertainty/calibrated_checkpoint"] = str(store_fitted(ckpt, uncertainty.fitted, run_dir))
        atomic_write_json(run_dir / "results.json", results)
        write_csv(run_dir / "per_action.csv", table)
        for lg in loggers:
            lg.log_metrics({f"test/{k}": v for k, v in flat.items() if isinstance(v, float)})
            log_table(lg, table)
        log.info("results: %s", {k: round(v, 2) for k, v in flat.items() if isinstance(v, float) and k.endswith("mpjpe")})
    return results


def models_of(ckpt: StoredCheckpoint, refined: bool) -> dict[str, str]:
    """The predictor and refiner config names of the evaluated checkpoint (``refiner``: none for the predictor
    alone): what the reports label their rows with."""
    return {"predictor": str(ckpt.cfg["predictor"]["name"]),
            "refiner": str(ckpt.cfg["refiner"]["name"]) if refined else "none"}


def store_fitted(ckpt: StoredCheckpoint, entry: dict[str, Any], run_dir: Path) -> Path:
    """``<run>/checkpoints/refiner/refiner.ckpt``: the evaluated checkpoint with the calibration fitted here."""
    key = entry_key(entry)
    dst = Path(run_dir) / "checkpoints" / "refiner" / "refiner.ckpt"
    store_calibration(ckpt.raw, dst, {key: entry})
    log.info("calibration %s (%s) stored in %s", key, entry["kind"], dst)
    return dst


def log_table(logger: Any, rows: list[dict[str, Any]]) -> None:
    """Per-action table to W&B (other loggers get the flat metrics only)."""
    if rows and hasattr(logger, "log_table"):
        keys = list(dict.fromkeys(k for r in rows for k in r))
        logger.log_table("test/per_action", columns=keys, data=[[r.get(k) for k in keys] for r in rows])
