"""A DRPoseModule from a checkpoint: built from its stored config (already checked and upgraded by
:mod:`drpose.checkpoints.stored`), its weights checked key by key."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from hydra.errors import InstantiationException
from omegaconf.errors import OmegaConfBaseException

from drpose.checkpoints.stored import StoredCheckpoint, read_checkpoint
from drpose.errors import UserError
from drpose.lit.build import NO_REFINER, drpose_module
from drpose.lit.drpose_module import DRPoseModule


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


def load_drpose(source: str | Path | StoredCheckpoint) -> tuple[DRPoseModule, dict[str, Any]]:
    """A DRPoseModule (eval mode) and its stored config, from a checkpoint read once (``StoredCheckpoint``)
    or a path (an exported ``refiner.ckpt``/``predictor.ckpt``, a Lightning checkpoint, a run folder)."""
    ckpt = source if isinstance(source, StoredCheckpoint) else read_checkpoint(source)
    path, cfg = ckpt.path, ckpt.cfg
    if ckpt.kind == "predictor":
        cfg = {**cfg, "refiner": {"name": NO_REFINER}}
    try:  # the stored config is data from the file: anything it fails to build is the file's fault
        module = drpose_module(cfg, calibration=ckpt.calibration)
        what = f"predictor={cfg['predictor']['name']} refiner={cfg['refiner']['name']}"
    except (KeyError, TypeError, ValueError, AttributeError, InstantiationException, OmegaConfBaseException) as err:
        if isinstance(err, ValueError) and str(path) in str(err):
            raise
        raise UserError(f"checkpoint {path}: its stored config does not build a model "
                        f"({type(err).__name__}: {err})") from err
    state = ckpt.state_dict
    if ckpt.kind == "predictor":
        load_state(module.predictor, {k.removeprefix("predictor."): v for k, v in state.items()}, path, what)
    else:
        load_state(module, state, path, what)
    return module.eval(), cfg
