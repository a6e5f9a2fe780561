"""Hypothesis-free baseline for an eval run's uncertainty: the detector's per-joint 2D noise level.

``python scripts/uncertainty_baseline.py <eval run folder> <data_2d_*.npz with metadata.noise.sigma_px>``
prints JSON: Spearman and AUSE (mm) of ``sigma_px[j]`` (one constant per joint, ties at average ranks /
discarded at their mean error) against the run's per-joint errors in ``uncertainty.npz``, next to the
run's own spread and root-distance numbers recomputed from the same file (docs/uncertainty.md).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import torch

from drpose.metrics.uncertainty import ause, spearman


def main(run: str, file_2d: str) -> dict[str, float]:
    arrays = np.load(Path(run) / "uncertainty.npz")
    meta = np.load(file_2d, allow_pickle=True)["metadata"].item()
    if "noise" not in meta or "sigma_px" not in meta["noise"]:
        raise SystemExit(f"{file_2d}: metadata has no noise.sigma_px (not a detector-like 2D file)")
    error = torch.as_tensor(arrays["error"])  # (N, 16) mm
    noise = torch.as_tensor(np.asarray(meta["noise"]["sigma_px"], dtype=np.float64)[arrays["joints"]]).expand_as(error)
    own = {"spread": torch.as_tensor(arrays["sigma"] * arrays["scale"]), "root_distance": torch.as_tensor(arrays["root_distance"]),
           "detector_sigma_px": noise}
    out = {}
    for name, value in own.items():
        out[f"{name}/spearman_joint"] = float(spearman(value, error))
        out[f"{name}/ause"] = float(ause(error, value))
    return out


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit("usage: python scripts/uncertainty_baseline.py <eval run folder> <data_2d_*.npz>")
    print(json.dumps(main(sys.argv[1], sys.argv[2]), indent=2))
