"""The smoothing sidecar ``<checkpoint stem>.smooth.json``: the post-hoc smoother chosen on the validation split
(``eval.smooth=fit``; :func:`drpose.inference.smoothing.choose_smoother`), tied to the checkpoint's weights by
their SHA-256 as the stopping-step sidecar is, so a retrained checkpoint never applies another's choice."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from drpose.checkpoints.stop_sidecar import weights_digest
from drpose.errors import UserError
from drpose.io import atomic_write_text


def smooth_sidecar(checkpoint: str | Path) -> Path:
    """``refiner.ckpt`` -> ``refiner.smooth.json`` in the same folder."""
    p = Path(checkpoint)
    return p.with_name(f"{p.stem}.smooth.json")


def store_smooth_choice(checkpoint: str | Path, state_dict: dict[str, torch.Tensor], choice: dict[str, Any]) -> Path:
    """Write ``choice`` (chosen on the validation split) beside the checkpoint, tied to its weights."""
    if choice.get("split") != "val":
        raise ValueError(f"a smoothing choice is made on the validation split only, not on {choice.get('split')!r}")
    path = smooth_sidecar(checkpoint)
    atomic_write_text(path, json.dumps({**choice, "weights_sha256": weights_digest(state_dict)}, indent=1) + "\n")
    return path


def read_smooth_choice(checkpoint: str | Path, state_dict: dict[str, torch.Tensor]) -> dict[str, Any]:
    """The stored choice of this checkpoint, refused unless it was chosen for these weights."""
    path = smooth_sidecar(checkpoint)
    hint = f"choose it first: python eval.py ckpt_path={checkpoint} eval.split=val eval.smooth=fit"
    if not path.is_file():
        raise UserError(f"eval.smooth=val: no {path}; {hint}")
    stored = json.loads(path.read_text())
    if stored.get("weights_sha256") != weights_digest(state_dict):
        raise UserError(f"eval.smooth=val: {path} was chosen for another version of {checkpoint}; {hint}")
    return stored
