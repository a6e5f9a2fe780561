"""``python train.py``: stage 1 trains the predictor, stage 2 the refiner on the frozen predictor, then
the test split is evaluated exactly as ``eval.py`` does (docs/method.md#training)."""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import hydra
import lightning as L
from hydra.utils import instantiate
from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint
from lightning.pytorch.utilities.exceptions import SIGTERMException
from omegaconf import DictConfig

import drpose.cli.hydra_config  # noqa: F401  (registers resolvers)
from drpose.checkpoints.files import export_checkpoint, load_checkpoint
from drpose.checkpoints.selection import read_selection, stage_selection
from drpose.checkpoints.stored import read_checkpoint, read_stored, stored_config
from drpose.cli.user_errors import reports_override_errors, reports_user_errors
from drpose.errors import TrainingDiverged, UserError
from drpose.evaluation.test_run import run_test
from drpose.evaluation.uncertainty import calibrate_after_training
from drpose.lit.build import NO_REFINER, drpose_module, predictor_module
from drpose.lit.divergence import DivergenceGuard
from drpose.lit.loading import load_drpose
from drpose.lit.trainer import build_loggers, build_trainer
from drpose.lit.training_callbacks import EpochSeed, SaveOnInterrupt
from drpose.locations import conf_dir
from drpose.settings import EvalSettings

log = logging.getLogger("drpose")


def resolve_run_dir(cfg: DictConfig) -> tuple[Path, bool]:
    """The run folder, and whether this run resumes an earlier one (``ckpt_path=last|<dir>|<last.ckpt>``)."""
    fresh = Path(cfg.paths.output_dir)
    if cfg.ckpt_path is None:
        return fresh, False
    if cfg.ckpt_path == "last":
        base = Path(cfg.paths.log_dir) / cfg.task_name
        found = sorted(base.glob("*/*/checkpoints/*/last.ckpt"), key=lambda p: p.stat().st_mtime)
        if not found:
            raise FileNotFoundError(f"ckpt_path=last: no run with checkpoints/*/last.ckpt under {base}")
        run = found[-1].parents[2]
    else:
        p = Path(cfg.ckpt_path)
        if p.is_dir():
            run = p
        elif p.is_file() and p.parent.parent.name == "checkpoints":
            run = p.parents[2]
        else:
            raise FileNotFoundError(f"ckpt_path={cfg.ckpt_path}: expected 'last', a run folder or <run>/checkpoints/<stage>/last.ckpt")
    if not (run / "checkpoints").is_dir():
        raise FileNotFoundError(f"ckpt_path={cfg.ckpt_path}: {run} has no checkpoints/ folder")
    log.info("resuming the run in %s", run)
    return run, True


def fit_stage(name: str, module: L.LightningModule, dm: L.LightningDataModule, cfg: DictConfig, select: str,
              run_dir: Path, max_epochs: int, resuming: bool) -> dict[str, Any]:
    """Train one stage (resuming from its last.ckpt when resuming); return the selected state and its info."""
    stage_dir = run_dir / "checkpoints" / name
    last = stage_dir / "last.ckpt"
    if last.is_file() and not resuming:
        raise FileExistsError(f"{stage_dir} already holds checkpoints of an earlier run: resume it with "
                              f"ckpt_path={run_dir}, or train into another folder")
    validate = dm.has_split("val")
    if not validate:
        log.warning("%s stage: the dataset has no validation split, so no model selection: the last epoch is kept", name)
    ckpt_cb = ModelCheckpoint(
        dirpath=stage_dir, filename="best", monitor="val/mpjpe" if validate else None, mode="min", save_last=True,
        save_top_k=1 if validate else 0, auto_insert_metric_name=False, enable_version_counter=False,
    )
    loggers = build_loggers(cfg, run_dir, name)
    callbacks = [ckpt_cb, EpochSeed(cfg.seed), SaveOnInterrupt(last)]
    callbacks += [instantiate(c) for c in (cfg.get("callbacks") or {}).values() if c is not None]
    callbacks.append(DivergenceGuard(name))  # after the configured callbacks: it sees the batch they saw
    if loggers:
        callbacks.append(LearningRateMonitor(logging_interval="epoch"))
    trainer = build_trainer(cfg, run_dir, callbacks, max_epochs=max_epochs, loggers=loggers,
                            **({} if validate else {"limit_val_batches": 0}))
    dm.train_stage(name)  # augment.stages: whether this stage's training rows are augmented
    try:
        trainer.fit(module, datamodule=dm, ckpt_path=str(last) if last.is_file() else None)
    except SIGTERMException:
        log.error("SIGTERM: stopped the %s stage cleanly; %s saved, resume with ckpt_path=%s", name, last, run_dir)
        raise SystemExit(143) from None
    except TrainingDiverged as err:  # one error line and exit code 3 (drpose.cli.user_errors)
        kept = f"{last} holds the last finite state" if last.is_file() else "no checkpoint was written"
        where = "" if str(err).startswith(f"{name} stage") else f"{name} stage: "
        raise TrainingDiverged(f"{where}{err}; {kept}") from None
    select = select if validate else "last"
    chosen = Path(ckpt_cb.best_model_path) if select == "best" and ckpt_cb.best_model_path else last
    ckpt = load_checkpoint(chosen)
    score = ckpt_cb.best_model_score
    val = score if select == "best" else trainer.callback_metrics.get("val/mpjpe") if validate else None
    # best.ckpt stores its epoch's 0-based index; the last epoch is the number of epochs trained.
    epoch = ckpt["epoch"] + 1 if select == "best" and chosen != last else trainer.current_epoch
    selection = stage_selection(select, validate, epoch, max_epochs, None if val is None else float(val))
    return {"state_dict": ckpt["state_dict"], "epoch": ckpt.get("epoch"), "selected": f"{select} ({chosen.name})",
            "best_val_mpjpe": float(score) if score is not None else None, "selection": selection}


def train(cfg: DictConfig) -> dict[str, Any]:
    settings = EvalSettings.from_config(cfg.eval, cfg.sampler)
    if settings.sampler.stop != "last":
        raise UserError("train.py evaluates the last sampling step (sampler.stop=last); choose the step on the "
                        "validation split afterwards: python eval.py ckpt_path=<refiner.ckpt> eval.split=val sampler.stop=fit")
    run_dir, resuming = resolve_run_dir(cfg)
    wall: dict[str, float | None] = {"predictor": None, "refiner": None}  # seconds of each trained stage
    L.seed_everything(cfg.seed, workers=True)
    cfgd = stored_config(cfg)
    dm = instantiate(cfg.data)
    ck = run_dir / "checkpoints"
    pred_export = ck / "predictor" / "predictor.ckpt"

    # Stage 1: the predictor (or the one given by stages.predictor.ckpt).
    if cfg.stages.predictor.get("ckpt"):
        given = read_checkpoint(cfg.stages.predictor.ckpt)
        pmodule, _ = load_drpose(given)
        pred_state = {f"predictor.{k}": v for k, v in pmodule.predictor.state_dict().items()}
        pred_selection = read_selection(given.raw, given.path).get("predictor")
        log.info("stage 1 skipped: predictor from %s", given.path)
    elif resuming and pred_export.is_file():
        raw = load_checkpoint(pred_export)
        pred_state, pred_selection = raw["state_dict"], read_selection(raw, pred_export).get("predictor")
        log.info("stage 1 already done: %s", pred_export)
    else:
        start = time.monotonic()
        info = fit_stage("predictor", predictor_module(cfgd), dm, cfg, settings.select, run_dir,
                         cfg.stages.predictor.max_epochs, resuming)
        wall["predictor"] = round(time.monotonic() - start, 1)
        export_checkpoint(pred_export, "predictor", cfgd, info)
        pred_state, pred_selection = info["state_dict"], info["selection"]
        log.info("stage 1 done: %s (%s, val MPJPE %s mm)", pred_export, info["selected"], info["best_val_mpjpe"])

    # Stage 2: the refiner on the frozen predictor.
    if cfg.refiner.name == NO_REFINER:
        ckpt = read_checkpoint(pred_export)
    else:
        module = drpose_module(cfgd)
        module.predictor.load_state_dict({k.removeprefix("predictor."): v for k, v in pred_state.items()})
        start = time.monotonic()
        info = fit_stage("refiner", module, dm, cfg, settings.select, run_dir, cfg.stages.refiner.max_epochs, resuming)
        wall["refiner"] = round(time.monotonic() - start, 1)
        final = ck / "refiner" / "refiner.ckpt"
        exported = export_checkpoint(final, "drpose", cfgd, {**info, "predictor_selection": pred_selection})
        # the spread's scale, on the validation split only
        ckpt = calibrate_after_training(read_stored(exported, final), cfg, settings.sampler, run_dir)
        log.info("stage 2 done: %s (%s, val MPJPE %s mm)", final, info["selected"], info["best_val_mpjpe"])

    module, _ = load_drpose(ckpt)  # exactly what eval.py builds from the file
    extra = {"data": cfgd["data"], "training_wall_time_s": wall}
    return run_test(module, dm, ckpt, settings, cfg, run_dir, extra=extra)


@reports_override_errors("train")  # an override Hydra cannot apply: one error line
@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="train")
@reports_user_errors
def main(cfg: DictConfig) -> float | None:
    return objective(train(cfg))


def objective(results: dict[str, Any]) -> float | None:
    """What train.py returns to Hydra (an optimising sweeper minimises it): the validation MPJPE of the last
    trained stage's kept epoch, None without a validation split; never a test-set number."""
    selection = results["selection"]
    stage = selection.get("refiner") or selection.get("predictor") or {}
    return stage.get("val_mpjpe")


if __name__ == "__main__":
    main()
