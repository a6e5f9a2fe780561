"""Shared plumbing of the entry points: trainers, loggers, model loading, the test pass, results files."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from drpose.calibrate import uncertainty_results
from drpose.checkpoint import AtomicCheckpointIO, load_checkpoint
from drpose.errors import UserError
from drpose.io import atomic_write_json, write_csv
from drpose.lit.drpose_module import DRPoseModule
from drpose.trust import check_targets
from drpose.provenance import provenance
from drpose.selection import read_selection
from drpose.stopping import check_stop, stop_results

log = logging.getLogger("drpose")
AVERAGING = {"groups": "plain keys: action-wise (mean of per-category means); *_framewise: mean over poses",
             "frames": "plain keys: mean over poses (frames); *_seqwise: mean of the per-sequence means; "
                       "*_framewise: mean over poses"}


def to_dict(cfg: DictConfig) -> dict[str, Any]:
    """Resolved config as plain containers, without Hydra's own node (stored in every checkpoint)."""
    out = OmegaConf.to_container(cfg, resolve=True)
    out.pop("hydra", None)
    return out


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


def module_cfg(ckpt: dict[str, Any], path: Path) -> dict[str, Any]:
    """The resolved config stored in a drpose checkpoint (exported or Lightning), in today's keys."""
    hparams = ckpt.get("hyper_parameters")
    cfg = ckpt.get("cfg") or (hparams.get("cfg") if isinstance(hparams, dict) else None)
    if not isinstance(cfg, dict) or not isinstance(cfg.get("predictor"), dict):
        raise UserError(f"{path} is not a drpose checkpoint: it holds no resolved config ('cfg')")
    return upgrade_stored_cfg(cfg)


def upgrade_stored_cfg(cfg: dict[str, Any]) -> dict[str, Any]:
    """Rename the keys of configs stored before the stage-1 settings left the predictor group: a copy with
    ``predictor.ckpt`` / ``predictor.loss`` under ``stages.predictor`` and ``sampler.sampler`` as
    ``sampler.method``. (Old ``inference_chunk`` keys stay: they are still constructor arguments.)"""
    predictor = dict(cfg["predictor"])
    moved = {k: predictor.pop(k) for k in ("ckpt", "loss") if k in predictor}
    stages = dict(cfg.get("stages") or {})
    stages["predictor"] = {**moved, **(stages.get("predictor") or {})}  # a stored stages value wins
    out = {**cfg, "predictor": predictor, "stages": stages}
    sampler = dict(cfg.get("sampler") or {})
    if "sampler" in sampler:
        sampler.setdefault("method", sampler.pop("sampler"))
        out["sampler"] = sampler
    return out


def load_state(module: torch.nn.Module, state: dict[str, torch.Tensor], path: Path, what: str) -> None:
    """load_state_dict that reports exactly which keys and shapes differ, refusing non-tensors and NaN/inf."""
    odd = [repr(k) for k, v in state.items() if not isinstance(k, str) or not isinstance(v, torch.Tensor)]
    if odd:
        raise UserError(f"checkpoint {path}: state_dict entries {', '.join(odd[:5])} are not named tensors")
    nonfinite = [k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if nonfinite:
        raise UserError(f"checkpoint {path}: tensors {nonfinite[:5]} hold NaN/inf (a diverged run?)")
    own = module.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = [f"{k}: checkpoint {tuple(state[k].shape)} vs model {tuple(own[k].shape)}"
              for k in sorted(set(own) & set(state)) if tuple(own[k].shape) != tuple(state[k].shape)]
    if missing or unexpected or shapes:
        def show(items):
            return ", ".join(items[:8]) + (f" ... ({len(items)} in all)" if len(items) > 8 else "")
        parts = [f"missing keys: {show(missing)}" if missing else "", f"unexpected keys: {show(unexpected)}" if unexpected else "",
                 f"shape mismatches: {show(shapes)}" if shapes else ""]
        raise UserError(f"checkpoint {path} does not fit {what}: " + "; ".join(p for p in parts if p))
    module.load_state_dict(state)


def load_drpose(path: str | Path) -> tuple[DRPoseModule, dict[str, Any]]:
    """A DRPoseModule from an exported ``refiner.ckpt``/``predictor.ckpt`` or a Lightning checkpoint."""
    path = Path(path)
    ckpt = load_checkpoint(path)
    if not isinstance(ckpt, dict) or not isinstance(ckpt.get("state_dict"), dict):
        raise UserError(f"{path} is not a drpose checkpoint: expected a dict with a 'state_dict' of tensors")
    check_targets(ckpt, path)  # before anything is built from the stored config
    try:  # the stored config is data from the file: anything it fails to build is the file's fault
        cfg = module_cfg(ckpt, path)
        hparams = ckpt.get("hyper_parameters")
        kind = ckpt.get("kind") or (hparams.get("kind") if isinstance(hparams, dict) else None)
        if kind == "predictor":
            cfg = {**cfg, "refiner": {"name": "none"}}
        module = DRPoseModule(cfg)
        what = f"predictor={cfg['predictor']['name']} refiner={cfg['refiner']['name']}"
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        if isinstance(err, ValueError) and str(path) in str(err):
            raise
        raise UserError(f"checkpoint {path}: its stored config does not build a model "
                         f"({type(err).__name__}: {err})") from err
    state = ckpt["state_dict"]
    if kind == "predictor":
        load_state(module.predictor, {k.removeprefix("predictor."): v for k, v in state.items()}, path, what)
    else:
        load_state(module, state, path, what)
    module.calibration = ckpt.get("calibration")  # drpose.calibrate: per-K scales of the spread, or None
    return module.eval(), cfg


def run_test(module: DRPoseModule, datamodule: L.LightningDataModule, cfg: DictConfig, run_dir: Path,
             extra: dict[str, Any]) -> dict[str, Any]:
    """Evaluate the test split (or ``eval.split``) as eval.py does; write results.json, per_action.csv, figures."""
    split = str(cfg.eval.get("split", "test"))
    if split not in ("test", "val") or not datamodule.has_split(split):
        raise UserError(f"eval.split={split}: expected test, or val for a dataset with a validation split "
                         f"({type(datamodule).__name__} has val: {datamodule.has_split('val')})")
    datamodule.eval_split = split
    module.test_sampler = OmegaConf.to_container(cfg.sampler, resolve=True)
    stop = check_stop(str(cfg.sampler.get("stop", "last")), split) if module.refiner is not None else "last"
    module.per_step = bool(cfg.eval.get("per_step", False)) or stop != "last"  # the stop choice reads the curves
    module.cfg = {**module.cfg, "eval": OmegaConf.to_container(cfg.eval, resolve=True)}
    loggers = build_loggers(cfg, run_dir, "test")
    trainer = build_trainer(cfg, run_dir, callbacks=[], max_epochs=1, loggers=loggers)
    trainer.test(module, datamodule=datamodule, verbose=False)
    flat, table = module.evaluator.compute()
    flat.update(uncertainty_results(module, cfg, run_dir, loggers, extra.get("checkpoint"), trainer.is_global_zero))
    arrays = datamodule.evaluation_dataset().arrays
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
        results.update(stop_results(stop, results, extra["checkpoint"], module.test_sampler))
        atomic_write_json(run_dir / "results.json", results)
        write_csv(run_dir / "per_action.csv", table)
        save_figures(module.figure_samples, run_dir / "figures", loggers)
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


def save_figures(samples: list[dict[str, torch.Tensor]], folder: Path, loggers: list[Any]) -> None:
    """Figure-5-style plots of the fixed figure samples (and to W&B when enabled)."""
    if not samples:
        return
    from drpose import vis

    folder.mkdir(parents=True, exist_ok=True)
    for s in samples:
        path = folder / f"sample_{s['row']:06d}.png"
        vis.plot_poses_3d(
            initial=s["initial"].numpy(), refined=s["refined"].numpy() if "refined" in s else None,
            hypotheses=s["hypotheses"].numpy() if "hypotheses" in s else None,
            ground_truth=s["ground_truth"].numpy(), title=f"test row {s['row']}", path=path,
        )
        for lg in loggers:
            if hasattr(lg, "log_image"):
                lg.log_image(key="test/poses", images=[str(path)], caption=[path.stem])
