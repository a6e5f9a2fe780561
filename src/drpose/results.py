"""Markdown tables of the CMU benchmark from the files ``make reproduce-cmu`` leaves in a folder:
``python -m drpose.results docs/results`` (see docs/results.md)."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from drpose.tables import table5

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
