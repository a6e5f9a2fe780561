"""The paired seeds table of two CMU recipes (issue 24 item 3): per seed, each recipe's test MPJPE and the
difference, then the differences' mean ± sd over the seeds both recipes ran.

    python scripts/paired_table.py <baseline folder> <recipe folder> [--seeds 1 2 3] [--names none all]
        [--refiner sgct]

Each folder holds what scripts/reproduce_cmu.sh keeps per seed (drpose.reporting.cmu_tables reads them):
the recipe's cmu_detector_s<seed>_h1k1.json (H=1, K=1), _h10k1.json (H=10, K=1) and _h1k1_val.csv (the
validation MPJPE of every epoch), and where another refiner was trained on the same frozen predictor, its
cmu_detector_s<seed>_<refiner>.json, _h10k1.json and _val.csv. --refiner picks, in both folders, the run of
that refiner (by the refiner its results.json stores), whichever role it had; by default each folder's
recipe. Test MPJPE is action-wise (frame-wise in brackets), mm; validation is the kept epoch's MPJPE on the
validation person. Nothing is chosen here: the recipe was chosen on validation before.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from drpose.reporting.cmu_tables import RECIPE, Files, Run, seed_runs, selected_val

ROWS = (  # (label, file suffix, key); "gain" rows are computed
    ("DC-GCT alone (initial)", ".json", "initial/mpjpe"),
    ("refined H=1, K=1", ".json", "p_agg/mpjpe"),
    ("JPMA H=10, K=1", "_h10k1.json", "j_agg/mpjpe"),
)


def pick(files: Files, seed: int, refiner: str | None) -> Run | None:
    """The seed's run of ``refiner`` (None: the recipe's), or None where the seed has none."""
    runs = seed_runs(files, "detector", seed)
    if refiner is None:
        return next((r for r in runs.values() if r.role == RECIPE), None)
    return runs.get(refiner)


def seed_numbers(files: Files, seed: int, refiner: str | None) -> dict[str, float | str] | None:
    """The test and validation figures of one seed's run (without H=10 where it was not run), or None where
    the run is not there."""
    run = pick(files, seed, refiner)
    if run is None or not all(files.has(run.name(x)) for x in (".json", "_val.csv")):
        return None
    out = {}
    for label, suffix, key in ROWS:
        if not files.has(run.name(suffix)):
            continue
        result = files.json(run.name(suffix))
        out[label], out[label + " frame-wise"] = result[key], result[key + "_framewise"]
    out["refiner's gain H=1"] = out["refined H=1, K=1"] - out["DC-GCT alone (initial)"]
    # the predictor's kept epoch is in the recipe's CSV (a refiner trained beside it records only its own)
    recipe = pick(files, seed, None)
    out["validation: predictor (kept epoch)"] = selected_val(files, recipe.name("_val.csv"), "predictor")
    out["validation: refined (kept epoch)"] = selected_val(files, run.name("_val.csv"), "refiner")
    out["refiner's gain on validation"] = out["validation: refined (kept epoch)"] - out["validation: predictor (kept epoch)"]
    out["refiner"] = run.label
    return out


def mean_sd(values: list[float]) -> str:
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.1f} (one seed)"
    return f"{statistics.mean(values):.1f} ± {statistics.stdev(values):.1f}"


def table(base: Path, recipe: Path, seeds: list[int], names: tuple[str, str], refiner: str | None = None) -> str:
    a = {s: seed_numbers(Files(base), s, refiner) for s in seeds}
    b = {s: seed_numbers(Files(recipe), s, refiner) for s in seeds}
    paired = [s for s in seeds if a[s] is not None and b[s] is not None]
    head = ["| figure (mm) | " + " | ".join(f"seed {s}: {names[0]} / {names[1]} / diff" for s in seeds)
            + f" | mean ± sd of the diff ({len(paired)} paired seed{'s' * (len(paired) != 1)}) |",
            "|---|" + "---|" * (len(seeds) + 1)]
    labels = [label for label, _, _ in ROWS] + ["refiner's gain H=1", "validation: predictor (kept epoch)",
                                                 "validation: refined (kept epoch)", "refiner's gain on validation"]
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
            vals = [runs[s][label] for s in seeds if runs[s] is not None and label in runs[s]]
            means.append(f"{label}, {name}: {mean_sd(vals)} over {len(vals)} seed(s)")
    models = [f"{name}: {', '.join(sorted({runs[s]['refiner'] for s in seeds if runs[s] is not None}))}"
              for name, runs in zip(names, (a, b))]
    return ("\n".join(head + lines) + "\n\n" + "\n".join(f"- {m}" for m in means) + "\n"
            + f"- models: {'; '.join(models)}\n")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument("baseline", type=Path)
    p.add_argument("recipe", type=Path)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--names", nargs=2, default=["none", "all"])
    p.add_argument("--refiner", default=None, help="the run of this refiner in both folders (default: each recipe)")
    args = p.parse_args()
    print(table(args.baseline, args.recipe, args.seeds, tuple(args.names), args.refiner), end="")


if __name__ == "__main__":
    main()
