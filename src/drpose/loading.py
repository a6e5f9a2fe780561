"""Checkpoint loading: the resolved config a drpose checkpoint stores, in today's keys, and the module it
builds (weights checked key by key). The entry points import these through :mod:`drpose.runner`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from hydra.errors import InstantiationException
from omegaconf.errors import OmegaConfBaseException

from drpose.checkpoint import load_checkpoint
from drpose.errors import UserError
from drpose.lit.build import drpose_module
from drpose.lit.drpose_module import DRPoseModule
from drpose.trust import check_targets

# The optimiser of checkpoints stored before ``optim`` named its class (conf/train.yaml).
OPTIM_OF_OLD_CHECKPOINTS = {"_target_": "drpose.lit.common.PublishedAdam", "_partial_": True}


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
    ``sampler.method``, and an ``optim`` without ``_target_`` naming :data:`OPTIM_OF_OLD_CHECKPOINTS`.
    (Old ``inference_chunk`` keys stay: they are still constructor arguments.)"""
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
        module = drpose_module(cfg, calibration=ckpt.get("calibration"))  # calibration: drpose.calibrate's
        what = f"predictor={cfg['predictor']['name']} refiner={cfg['refiner']['name']}"
    except (KeyError, TypeError, ValueError, AttributeError, InstantiationException, OmegaConfBaseException) as err:
        if isinstance(err, ValueError) and str(path) in str(err):
            raise
        raise UserError(f"checkpoint {path}: its stored config does not build a model "
                         f"({type(err).__name__}: {err})") from err
    state = ckpt["state_dict"]
    if kind == "predictor":
        load_state(module.predictor, {k.removeprefix("predictor."): v for k, v in state.items()}, path, what)
    else:
        load_state(module, state, path, what)
    return module.eval(), cfg


