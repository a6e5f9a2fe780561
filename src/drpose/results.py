"""Markdown tables of the CMU benchmark from the files ``make reproduce-cmu`` leaves in a folder:
``python -m drpose.results docs/results`` (see docs/results.md)."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from drpose.tables import table4, table5

MODES = (("initial", "initial predictor (DC-GCT)"), ("j_agg", "DRPose, refined"))


def _f(v) -> str:
    return "" if v is None else f"{float(v):.1f}"


def single_hypothesis(res: dict, label: str) -> str:
    """Initial vs refined at H=1, K=1: action-wise mean (frame-wise in brackets)."""
    lines = [f"**{label}**, H=1, K=1, {res['n_samples']} test poses:", "",
             "| model | MPJPE | P-MPJPE |", "|---|---|---|"]
    for mode, name in MODES:
        if f"{mode}/mpjpe" in res:
            lines.append(f"| {name} | {_f(res[f'{mode}/mpjpe'])} ({_f(res[f'{mode}/mpjpe_framewise'])}) | "
                         f"{_f(res[f'{mode}/p_mpjpe'])} ({_f(res[f'{mode}/p_mpjpe_framewise'])}) |")
    return "\n".join(lines) + "\n\nmm; action-wise mean over the test categories, frame-wise mean in brackets.\n"


def per_category(path: Path) -> str:
    rows = list(csv.DictReader(path.open()))
    lines = ["| category | poses | initial MPJPE | refined MPJPE |", "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['action']} | {r['n']} | {_f(r.get('initial/mpjpe'))} | {_f(r.get('j_agg/mpjpe'))} |")
    return "\n".join(lines) + "\n"


# Table 4 cells: (predictor, refiner) -> the results file ``cmu_<protocol>_<name>.json`` of its run.
TABLE4_RUNS = {("dcgct", "sgct_prm"): "h1k1", ("dcgct", "sgct"): "table4_dcgct_sgct",
               ("htnet", "sgct_prm"): "table4_htnet_sgct_prm", ("htnet", "sgct"): "table4_htnet_sgct"}


def ablation_rows(folder: Path, kp: str) -> list[dict]:
    """Table 4 rows; refiner=none is the frozen predictor of that predictor's runs (the same in each)."""
    rows = []
    for pred in ("dcgct", "htnet"):
        found = {ref: json.loads(path.read_text()) for ref in ("sgct", "sgct_prm")
                 if (path := folder / f"cmu_{kp}_{TABLE4_RUNS[(pred, ref)]}.json").is_file()}
        if not found:
            continue
        initial = {run["initial/mpjpe"] for run in found.values()}
        if max(initial) - min(initial) > 1e-6:
            raise ValueError(f"{folder}: the {pred} runs of protocol {kp} have different initial predictors "
                             f"(initial MPJPE {sorted(initial)}); Table 4 needs one frozen predictor per row group")
        first = next(iter(found.values()))
        rows.append({"predictor": pred, "refiner": "none", "initial/mpjpe": first["initial/mpjpe"],
                     "initial/p_mpjpe": first["initial/p_mpjpe"]})
        rows += [{"predictor": pred, "refiner": ref, **run} for ref, run in found.items()]
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m drpose.results", description=__doc__)
    parser.add_argument("folder")
    folder = Path(parser.parse_args(argv).folder)
    out = []
    for kp in ("detector", "gt"):
        single = folder / f"cmu_{kp}_h1k1.json"
        if not single.is_file():
            continue
        label = {"detector": "Detected 2D (headline)", "gt": "Ground-truth 2D"}[kp]
        out += [f"## {label}", "", single_hypothesis(json.loads(single.read_text()), label),
                per_category(folder / f"cmu_{kp}_h1k1_per_action.csv")]
        ablation = ablation_rows(folder, kp)
        if len(ablation) > 2:  # more than DC-GCT with SGCT-PRM alone
            out += [f"Table 4 ablation ({label}), H=1, K=1, full test set:", "", table4(ablation)]
        for k in (1, 100):
            grid = folder / f"cmu_{kp}_table5_K{k}.csv"
            if grid.is_file():
                rows = list(csv.DictReader(grid.open()))
                n = rows[0].get("n_samples", "?") if rows else "?"
                out += [f"Table 5, K={k}, on {n} evenly spaced test poses (fixed subset):", "", table5(rows)]
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
