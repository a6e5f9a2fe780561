"""Every calibration kind fitted on a validation eval's uncertainty.npz, scored on a test eval's (diagnostic).

    python scripts/calibration_kinds.py <val run>/uncertainty.npz <test run>/uncertainty.npz

Prints, per kind of drpose.metrics.calibration, the test ECE (pooled and mean per joint) and the in-sample
validation ECE, then the kind the chooser takes from validation alone. The test numbers describe what each
kind would have given; they are never used to choose one (docs/uncertainty.md).
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from drpose.metrics.calibration import KINDS, choose_calibration, fit
from drpose.metrics.uncertainty import expected_calibration_error, per_joint_ece, pit, spearman


def ece(error: torch.Tensor, sigma: torch.Tensor, radius_map: torch.Tensor | None) -> float:
    return float(expected_calibration_error(pit(error, sigma, radius_map)))


def main(val_npz: str, test_npz: str) -> None:
    (sv, ev), (st, et) = ((torch.as_tensor(d["sigma"], dtype=torch.float64), torch.as_tensor(d["error"], dtype=torch.float64))
                          for d in (np.load(val_npz), np.load(test_npz)))
    print(f"validation: {len(sv)} poses, mean error {ev.mean():.1f} mm, mean sigma {sv.mean():.1f} mm, "
          f"median err/sigma {(ev / sv).median():.2f}, Spearman {spearman(sv, ev):.3f}")
    print(f"test: {len(st)} poses, mean error {et.mean():.1f} mm, mean sigma {st.mean():.1f} mm, "
          f"median err/sigma {(et / st).median():.2f}, Spearman {spearman(st, et):.3f}")
    print("kind,test_ece,test_ece_per_joint,val_ece_in_sample")
    for kind in KINDS:
        scale, radius_map = fit(kind, sv, ev)
        per_joint = float(per_joint_ece(pit(et, st * scale, radius_map)))
        print(f"{kind},{ece(et, st * scale, radius_map):.3f},{per_joint:.3f},{ece(ev, sv * scale, radius_map):.3f}")
    print("chosen on validation:", choose_calibration(sv, ev)["kind"])


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__.strip().splitlines()[2].strip())
    main(*sys.argv[1:])
