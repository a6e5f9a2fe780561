"""The paired seeds table of two CMU recipes (issue 24 item 3): per seed, each recipe's test MPJPE and the
difference, then the differences' mean ± sd over the seeds both recipes ran.

    python scripts/paired_table.py <baseline folder> <recipe folder> [--seeds 1 2 3] [--names none all]

Each folder holds what scripts/reproduce_cmu.sh keeps per seed: cmu_detector_s<seed>_h1k1.json (H=1, K=1),
cmu_detector_s<seed>_h10k1.json (H=10, K=1) and cmu_detector_s<seed>_h1k1_val.csv (the validation MPJPE of
every epoch), and where SGCT=1 ran, cmu_detector_s<seed>_sgct.json and _sgct_val.csv (SGCT without the PRM on
the same frozen predictor: two more rows). Test MPJPE is action-wise (frame-wise in brackets), mm; validation
is the kept epoch's MPJPE on the validation person. Nothing is chosen here: the recipe was chosen on
validation before.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from pathlib import Path

ROWS = (  # (label, file, key); "gain" rows are computed
    ("DC-GCT alone (initial)", "h1k1", "initial/mpjpe"),
    ("refined H=1, K=1", "h1k1", "p_agg/mpjpe"),
    ("JPMA H=10, K=1", "h10k1", "j_agg/mpjpe"),
)


SGCT_ROWS = ("SGCT alone: refined H=1, K=1", "validation: SGCT alone (kept epoch)")


def kept_epochs(val_csv: Path) -> dict[str, float]:
    """The validation MPJPE of each stage's kept epoch."""
    with val_csv.open() as fh:
        return {r["stage"]: float(r["val_mpjpe"]) for r in csv.DictReader(fh) if r["selected"] == "1"}


def seed_numbers(folder: Path, seed: int) -> dict[str, float] | None:
    """The test and validation figures of one seed, or None where the seed's files are not there."""
    files = {kind: folder / f"cmu_detector_s{seed}_{kind}.json" for kind in ("h1k1", "h10k1")}
    val_csv = folder / f"cmu_detector_s{seed}_h1k1_val.csv"
    if not all(f.is_file() for f in (*files.values(), val_csv)):
        return None
    results = {kind: json.loads(f.read_text()) for kind, f in files.items()}
    out = {}
    for label, kind, key in ROWS:
        out[label] = results[kind][key]
        out[label + " frame-wise"] = results[kind][key + "_framewise"]
    out["refiner's gain H=1"] = out["refined H=1, K=1"] - out["DC-GCT alone (initial)"]
    kept = kept_epochs(val_csv)
    out["validation: predictor (kept epoch)"] = kept["predictor"]
    out["validation: refined (kept epoch)"] = kept["refiner"]
    out["refiner's gain on validation"] = kept["refiner"] - kept["predictor"]
    sgct, sgct_val = folder / f"cmu_detector_s{seed}_sgct.json", folder / f"cmu_detector_s{seed}_sgct_val.csv"
    if sgct.is_file() and sgct_val.is_file():
        result = json.loads(sgct.read_text())
        out[SGCT_ROWS[0]], out[SGCT_ROWS[0] + " frame-wise"] = result["p_agg/mpjpe"], result["p_agg/mpjpe_framewise"]
        out[SGCT_ROWS[1]] = kept_epochs(sgct_val)["refiner"]
    return out


def mean_sd(values: list[float]) -> str:
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.1f} (one seed)"
    return f"{statistics.mean(values):.1f} ± {statistics.stdev(values):.1f}"


def table(base: Path, recipe: Path, seeds: list[int], names: tuple[str, str]) -> str:
    a = {s: seed_numbers(base, s) for s in seeds}
    b = {s: seed_numbers(recipe, s) for s in seeds}
    paired = [s for s in seeds if a[s] is not None and b[s] is not None]
    head = ["| figure (mm) | " + " | ".join(f"seed {s}: {names[0]} / {names[1]} / diff" for s in seeds)
            + f" | mean ± sd of the diff ({len(paired)} paired seed{'s' * (len(paired) != 1)}) |",
            "|---|" + "---|" * (len(seeds) + 1)]
    labels = [label for label, _, _ in ROWS] + ["refiner's gain H=1", "validation: predictor (kept epoch)",
                                                 "validation: refined (kept epoch)", "refiner's gain on validation"]
    labels += [label for label in SGCT_ROWS if any(label in runs[s] for runs in (a, b) for s in paired)]
    lines = []
    for label in labels:
        cells = []
        for s in seeds:
            if a[s] is None or b[s] is None or label not in a[s] or label not in b[s]:
                have = b[s] is not None and label in b[s]
                cells.append(f"{b[s][label]:.1f} (no {names[0]} run)" if have else "not run")
                continue
            fw = f" ({a[s][label + ' frame-wise']:.1f} / {b[s][label + ' frame-wise']:.1f})" \
                if label + " frame-wise" in a[s] else ""
            cells.append(f"{a[s][label]:.1f} / {b[s][label]:.1f} / {b[s][label] - a[s][label]:+.1f}{fw}")
        diffs = [b[s][label] - a[s][label] for s in paired if label in a[s] and label in b[s]]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {mean_sd(diffs)} |")
    means = []
    for label in labels[:3]:
        for name, runs in zip(names, (a, b)):
            vals = [runs[s][label] for s in seeds if runs[s] is not None]
            means.append(f"{label}, {name}: {mean_sd(vals)} over {len(vals)} seed(s)")
    return "\n".join(head + lines) + "\n\n" + "\n".join(f"- {m}" for m in means) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument("baseline", type=Path)
    p.add_argument("recipe", type=Path)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--names", nargs=2, default=["none", "all"])
    args = p.parse_args()
    print(table(args.baseline, args.recipe, args.seeds, tuple(args.names)), end="")


if __name__ == "__main__":
    main()
