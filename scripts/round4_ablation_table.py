"""The round-4 augmentation ablation table of docs/results.md from its raw files.

python scripts/round4_ablation_table.py docs/results/round4/ablation aug_none errors_only bone_length ...
Validation MPJPE per epoch (refiner_metrics.csv) and the test keys of results.json, each against aug_none.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path


def load(run: Path) -> tuple[list[float], dict]:
    with open(run / "refiner_metrics.csv") as f:
        val = [float(r["val/mpjpe"]) for r in csv.DictReader(f) if r.get("val/mpjpe")]
    return val, json.loads((run / "results.json").read_text())


def main(root: Path, names: list[str]) -> None:
    base_val, base = load(root / "aug_none")
    print("| `augment` | validation CMU49, epoch 1 / 2 / 3 / 4 | epoch 4 vs none | test H=1 (frame-wise) | vs none "
          "| test MPJVE / accel. error |")
    print("|---|---|---|---|---|---|")
    for name in names:
        val, r = load(root / name)
        print(f"| {name} | {' / '.join(f'{v:.1f}' for v in val)} | {val[-1] - base_val[-1]:+.1f} | "
              f"{r['p_agg/mpjpe']:.1f} ({r['p_agg/mpjpe_framewise']:.1f}) | "
              f"{r['p_agg/mpjpe'] - base['p_agg/mpjpe']:+.1f} | {r['p_agg/mpjve']:.1f} / {r['p_agg/accel_error']:.1f} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]), sys.argv[2:])
