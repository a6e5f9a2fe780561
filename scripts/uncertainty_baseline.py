"""Hypothesis-free baseline for an eval run's uncertainty: the detector's per-joint 2D noise level.

``python scripts/uncertainty_baseline.py <eval run folder> <data_2d_*.npz> [<checkpoint>]`` prints JSON:
Spearman and AUSE (mm) of ``sigma_px[j]`` from the 2D file's ``metadata.noise`` (one constant per joint,
ties at average ranks / discarded at their mean error) against the run's per-joint errors in
``uncertainty.npz``, next to the run's own spread and root-distance numbers from the same file
(docs/uncertainty.md). With a checkpoint, its stored calibration for the run's K is applied to the saved
spread of that calibration's definition with the function eval.py uses (``calibrated/*``: what
``eval.calibrate=stored`` reports).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import torch

from drpose.checkpoints.calibration import stored_calibration
from drpose.checkpoints.stored import read_checkpoint
from drpose.metrics.uncertainty import ause, spearman, spread_sigma, summarize

USAGE = "usage: python scripts/uncertainty_baseline.py <eval run folder> <data_2d_*.npz> [<checkpoint>]"


def main(run: str, file_2d: str, ckpt: str | None = None) -> dict[str, float | str]:
    arrays = np.load(Path(run) / "uncertainty.npz")
    meta = np.load(file_2d, allow_pickle=True)["metadata"].item()
    if "noise" not in meta or "sigma_px" not in meta["noise"]:
        raise SystemExit(f"{file_2d}: metadata has no noise.sigma_px (not a detector-like 2D file)")
    error = torch.as_tensor(arrays["error"])  # (N, 16) mm
    noise = torch.as_tensor(np.asarray(meta["noise"]["sigma_px"], dtype=np.float64)[arrays["joints"]]).expand_as(error)
    sources = {"spread": torch.as_tensor(arrays["sigma"] * arrays["scale"]),
               "root_distance": torch.as_tensor(arrays["root_distance"]), "detector_sigma_px": noise}
    out: dict[str, float | str] = {}
    for name, value in sources.items():
        out[f"{name}/spearman_joint"] = float(spearman(value, error))
        out[f"{name}/ause"] = float(ause(error, value))
    if ckpt is not None:
        results = json.loads((Path(run) / "results.json").read_text())
        sampler = {"K": results["K"], "H": results["H"]}
        scale, radius_map, spread, note = stored_calibration(read_checkpoint(ckpt).calibration, sampler)
        if scale is None:
            raise SystemExit(f"{ckpt}: {note}")
        if "sigma_flip" not in arrays.files and spread != "hypotheses":
            raise SystemExit(f"{run}/uncertainty.npz has no sigma_flip (an older eval), needed by the {spread} spread")
        parts = ("sigma_hypotheses", "sigma_flip") if "sigma_flip" in arrays.files else ("sigma", "sigma")
        sigma = spread_sigma(*(torch.as_tensor(arrays[k]) for k in parts), spread)
        res = summarize(sigma, error, scale, radius_map=radius_map)
        out.update({f"calibrated/{k}": v for k, v in res.items() if isinstance(v, float)})
        out["calibrated/calibration"] = note
    return out


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        raise SystemExit(USAGE)
    print(json.dumps(main(*sys.argv[1:]), indent=2))
