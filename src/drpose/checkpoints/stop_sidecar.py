"""The stopping-step sidecar ``<checkpoint stem>.stop.json``: the DDIM steps chosen on the validation split
(:mod:`drpose.evaluation.stopping_step`), one entry per sampler setting, tied to the checkpoint's weights by
their SHA-256 so that a retrained checkpoint never reads another's choice."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import torch

from drpose.io import atomic_write_text

SETTING_KEYS = ("H", "K", "eta", "method", "flip")


def sidecar(checkpoint: str | Path) -> Path:
    """``refiner.ckpt`` -> ``refiner.stop.json`` in the same folder."""
    p = Path(checkpoint)
    return p.with_name(f"{p.stem}.stop.json")


def weights_digest(state_dict: dict[str, torch.Tensor]) -> str:
    """SHA-256 of a checkpoint's weights (names, dtypes, shapes, values): metadata edits keep it."""
    h = hashlib.sha256()
    for name, value in sorted(state_dict.items()):
        t = value.detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.view(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def setting(sampler: dict[str, Any]) -> dict[str, Any]:
    """The sampler settings a stopping step is specific to."""
    return {"H": int(sampler["H"]), "K": int(sampler["K"]), "eta": float(sampler["eta"]),
            "method": sampler["method"], "flip": bool(sampler["flip"])}


def store_stop_entry(checkpoint: str | Path, state_dict: dict[str, torch.Tensor], entry: dict[str, Any]) -> Path:
    """Add ``entry`` (replacing the one of the same setting) to the checkpoint's sidecar; entries of other
    weights are dropped."""
    path = sidecar(checkpoint)
    stored = json.loads(path.read_text()) if path.is_file() else {}
    digest = weights_digest(state_dict)
    entries = stored.get("entries", []) if stored.get("weights_sha256") == digest else []
    entries = [e for e in entries if {k: e[k] for k in SETTING_KEYS} != {k: entry[k] for k in SETTING_KEYS}]
    entries = sorted([*entries, entry], key=lambda e: (e["H"], e["K"]))
    atomic_write_text(path, json.dumps({"checkpoint": Path(checkpoint).name, "weights_sha256": digest,
                                        "entries": entries}, indent=1) + "\n")
    return path


def read_stop_entry(checkpoint: str | Path, state_dict: dict[str, torch.Tensor], sampler: dict[str, Any]) -> dict[str, Any]:
    """The stored entry of this checkpoint and sampler setting (clear errors when there is none)."""
    path = sidecar(checkpoint)
    hint = (f"choose it first: python eval.py ckpt_path={checkpoint} eval.split=val sampler.stop=fit "
            f"sampler.H={sampler['H']} sampler.K={sampler['K']}")
    if not path.is_file():
        raise FileNotFoundError(f"sampler.stop=val: no {path}; {hint}")
    stored = json.loads(path.read_text())
    if stored.get("weights_sha256") != weights_digest(state_dict):
        raise ValueError(f"sampler.stop=val: {path} was fitted on another version of {checkpoint}; {hint}")
    want = setting(sampler)
    for entry in stored.get("entries", []):
        if {k: entry[k] for k in SETTING_KEYS} == want:
            if entry.get("split") != "val":
                raise ValueError(f"{path}: entry {want} was not chosen on the validation split")
            return {"file": str(path), **entry}
    have = [{k: e[k] for k in SETTING_KEYS} for e in stored.get("entries", [])]
    raise KeyError(f"sampler.stop=val: {path} has no entry for {want} (it has {have}); {hint}")
