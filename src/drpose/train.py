"""``python train.py``: stage 1 trains the predictor, stage 2 the refiner on the frozen predictor, then
the test split is evaluated exactly as ``eval.py`` does (docs/method.md#training)."""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path
from typing import Any

import hydra
import lightning as L
from hydra.utils import instantiate
from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint
from lightning.pytorch.utilities.exceptions import SIGTERMException
from omegaconf import DictConfig

import drpose.config  # noqa: F401  (registers resolvers)
from drpose.callbacks.divergence import DIVERGED_EXIT, DivergenceGuard, TrainingDiverged
from drpose.callbacks.training import EpochSeed, SaveOnInterrupt
from drpose.calibrate import calibrate_after_training
from drpose.checkpoint import load_checkpoint, save_checkpoint
from drpose.cli_errors import reports_override_errors, reports_user_errors
from drpose.lit.build import NO_REFINER, drpose_module, predictor_module
from drpose.loading import load_drpose
from drpose.locations import conf_dir
from drpose.runner import run_test, to_dict
from drpose.selection import read_selection, stage_selection
from drpose.threads import configure_threads
from drpose.trainers import build_loggers, build_trainer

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


def fit_stage(name: str, module: L.LightningModule, dm: L.LightningDataModule, cfg: DictConfig,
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
    try:
        trainer.fit(module, datamodule=dm, ckpt_path=str(last) if last.is_file() else None)
    except SIGTERMException:
        log.error("SIGTERM: stopped the %s stage cleanly; %s saved, resume with ckpt_path=%s", name, last, run_dir)
        raise SystemExit(143) from None
    except TrainingDiverged as err:
        kept = f"{last} holds the last finite state" if last.is_file() else "no checkpoint was written"
        where = "" if str(err).startswith(f"{name} stage") else f"{name} stage: "
        print(f"error: {where}{err}; {kept}", file=sys.stderr, flush=True)
        raise SystemExit(DIVERGED_EXIT) from None
    select = cfg.eval.get("select", "best") if validate else "last"
    chosen = Path(ckpt_cb.best_model_path) if select == "best" and ckpt_cb.best_model_path else last
    ckpt = load_checkpoint(chosen)
    score = ckpt_cb.best_model_score
    val = score if select == "best" else trainer.callback_metrics.get("val/mpjpe") if validate else None
    # best.ckpt stores its epoch's 0-based index; the last epoch is the number of epochs trained.
    epoch = ckpt["epoch"] + 1 if select == "best" and chosen != last else trainer.current_epoch
    selection = stage_selection(select, validate, epoch, max_epochs, None if val is None else float(val))
    return {"state_dict": ckpt["state_dict"], "epoch": ckpt.get("epoch"), "selected": f"{select} ({chosen.name})",
            "best_val_mpjpe": float(score) if score is not None else None, "selection": selection}


def export(path: Path, kind: str, cfg: dict[str, Any], info: dict[str, Any]) -> None:
    """A compact, self-contained checkpoint: weights + resolved config (read with weights_only=True)."""
    save_checkpoint({"kind": kind, "cfg": cfg, **info}, path)


def train(cfg: DictConfig) -> dict[str, Any]:
    if cfg.sampler.get("stop", "last") != "last":
        raise ValueError("train.py evaluates the last sampling step (sampler.stop=last); choose the step on the "
                         "validation split afterwards: python eval.py ckpt_path=<refiner.ckpt> eval.split=val sampler.stop=fit")
    run_dir, resuming = resolve_run_dir(cfg)
    wall: dict[str, float | None] = {"predictor": None, "refiner": None}  # seconds of each trained stage
    L.seed_everything(cfg.seed, workers=True)
    cfgd = to_dict(cfg)
    dm = instantiate(cfg.data)
    ck = run_dir / "checkpoints"
    pred_export = ck / "predictor" / "predictor.ckpt"

    # Stage 1: the predictor (or the one given by stages.predictor.ckpt).
    if cfg.stages.predictor.get("ckpt"):
        src = pred_source = Path(cfg.stages.predictor.ckpt)
        pmodule, _ = load_drpose(src)
        pred_state = {f"predictor.{k}": v for k, v in pmodule.predictor.state_dict().items()}
        log.info("stage 1 skipped: predictor from %s", src)
    elif resuming and pred_export.is_file():
        pred_state, pred_source = load_checkpoint(pred_export)["state_dict"], pred_export
        log.info("stage 1 already done: %s", pred_export)
    else:
        start, pred_source = time.monotonic(), pred_export
        info = fit_stage("predictor", predictor_module(cfgd), dm, cfg, run_dir, cfg.stages.predictor.max_epochs, resuming)
        wall["predictor"] = round(time.monotonic() - start, 1)
        export(pred_export, "predictor", cfgd, info)
        pred_state = info["state_dict"]
        log.info("stage 1 done: %s (%s, val MPJPE %s mm)", pred_export, info["selected"], info["best_val_mpjpe"])
    final = pred_export

    # Stage 2: the refiner on the frozen predictor.
    module = drpose_module(cfgd)
    module.predictor.load_state_dict({k.removeprefix("predictor."): v for k, v in pred_state.items()})
    if cfg.refiner.name != NO_REFINER:
        start = time.monotonic()
        info = fit_stage("refiner", module, dm, cfg, run_dir, cfg.stages.refiner.max_epochs, resuming)
        wall["refiner"] = round(time.monotonic() - start, 1)
        final = ck / "refiner" / "refiner.ckpt"
        export(final, "drpose", cfgd, {**info, "predictor_selection": read_selection(pred_source).get("predictor")})
        calibrate_after_training(final, cfg, run_dir)  # the spread's scale, on the validation split only
        module.load_state_dict(info["state_dict"])
        log.info("stage 2 done: %s (%s, val MPJPE %s mm)", final, info["selected"], info["best_val_mpjpe"])

    module, _ = load_drpose(final)  # exactly what eval.py will load
    extra = {"checkpoint": str(final), "data": cfgd["data"], "training_wall_time_s": wall}
    return run_test(module, dm, cfg, run_dir, extra=extra)


@reports_override_errors("train")  # an override Hydra cannot apply: one error line (drpose.errors)
@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="train")
@reports_user_errors
def main(cfg: DictConfig) -> float | None:
    configure_threads(cfg.get("threads", "auto"))  # before any torch work (drpose.threads)
    return objective(train(cfg))


def objective(results: dict[str, Any]) -> float | None:
    """What train.py returns to Hydra (an optimising sweeper minimises it): the validation MPJPE of the last
    trained stage's kept epoch, None without a validation split; never a test-set number."""
    selection = results["selection"]
    stage = selection.get("refiner") or selection.get("predictor") or {}
    return stage.get("val_mpjpe")


if __name__ == "__main__":
    main()
