"""Checkpoint files: found from what the user typed, written atomically (temp file, then rename), read with
``weights_only=True`` (nothing in a file runs code); Lightning's checkpoint IO does the same."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from lightning.pytorch.plugins.io import TorchCheckpointIO

from drpose.errors import TrainingDiverged, UserError
from drpose.io import atomic_write


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file, or a training run folder (its refiner.ckpt, else its predictor.ckpt)."""
    p = Path(path)
    if p.is_dir():
        for cand in (p / "checkpoints/refiner/refiner.ckpt", p / "checkpoints/predictor/predictor.ckpt"):
            if cand.is_file():
                return cand
        raise FileNotFoundError(f"ckpt_path={path}: no checkpoints/refiner/refiner.ckpt or checkpoints/predictor/predictor.ckpt in it")
    if not p.is_file():
        raise FileNotFoundError(f"ckpt_path={path}: no such checkpoint file")
    return p


def save_checkpoint(obj: dict[str, Any], path: str | Path) -> None:
    """torch.save, atomically."""
    atomic_write(path, lambda f: torch.save(obj, f))


def export_checkpoint(path: Path, kind: str, cfg: dict[str, Any], info: dict[str, Any]) -> dict[str, Any]:
    """A compact, self-contained checkpoint of one trained stage (``kind``: predictor | drpose): its weights,
    the run's resolved config and the record of the kept epoch (``info``); returns the dict written."""
    out = {"kind": kind, "cfg": cfg, **info}
    save_checkpoint(out, path)
    return out


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """torch.load with ``weights_only=True`` (no code runs), with a clear error for a bad file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:  # noqa: BLE001 - re-raised with the file named
        raise UserError(f"cannot read checkpoint {path} safely (weights_only=True): {err}") from err


class AtomicCheckpointIO(TorchCheckpointIO):
    """Lightning checkpoint IO that writes atomically and loads with ``weights_only=True``."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path: str | Path, storage_options: Any = None) -> None:
        """Refuses weights with NaN/inf: a training checkpoint (``last.ckpt``, ``best.ckpt``) is never
        overwritten by a diverged state."""
        bad = [k for k, v in (checkpoint.get("state_dict") or {}).items()
               if isinstance(v, torch.Tensor) and v.is_floating_point() and not torch.isfinite(v).all()]
        if bad:
            raise TrainingDiverged(f"not writing {path}: tensors {bad[:3]} hold NaN/inf (epoch "
                                   f"{checkpoint.get('epoch')}, step {checkpoint.get('global_step')})")
        save_checkpoint(checkpoint, path)

    def load_checkpoint(self, path: str | Path, map_location: Any = None, weights_only: bool | None = None) -> dict[str, Any]:
        return load_checkpoint(path, map_location=map_location or "cpu")
