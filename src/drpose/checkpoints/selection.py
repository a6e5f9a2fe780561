"""Which epoch of each training stage was kept, and why: stored in the exported checkpoints
(``selection``, and ``predictor_selection`` in ``refiner.ckpt``) and copied into ``results.json``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

RULES = {
    "best": "lowest validation MPJPE (val/mpjpe) over the epochs",
    "last": "last epoch (eval.select=last)",
    "no_val": "last epoch (the dataset has no validation split, e.g. data.val_clip_every=0)",
}


def stage_selection(select: str, validate: bool, epoch: int | None, max_epochs: int, val_mpjpe: float | None) -> dict[str, Any]:
    """The record of one stage's choice (``epoch``: 1-based, the kept epoch)."""
    rule = "no_val" if not validate else select
    if rule not in RULES:
        raise ValueError(f"eval.select={select!r}: expected 'best' or 'last'")
    return {"rule": RULES[rule], "epoch": None if epoch is None else int(epoch), "max_epochs": int(max_epochs),
            "val_mpjpe": None if val_mpjpe is None else float(val_mpjpe)}


def read_selection(ckpt: dict[str, Any], path: str | Path) -> dict[str, Any]:
    """{stage: record} of an exported checkpoint's dict (read from ``path``); a Lightning checkpoint gives
    its epoch only."""
    kind = ckpt.get("kind") or (ckpt.get("hyper_parameters") or {}).get("kind")
    out: dict[str, Any] = {}
    if kind == "predictor":
        out["predictor"] = ckpt.get("selection")
    else:
        out["predictor"] = ckpt.get("predictor_selection")
        out["refiner"] = ckpt.get("selection")
    if "selection" not in ckpt:
        epoch = ckpt.get("epoch")
        out = {"note": f"{Path(path).name} records no selection (a Lightning checkpoint or one exported "
                       f"before selections were stored); epoch index {epoch}"}
    return out
