"""Paper-style tables from a sweep's ``summary.csv``: ``python -m drpose.reporting.sweep_tables table5|table4 <sweep dir>``."""

from __future__ import annotations

import csv
from pathlib import Path

from drpose.cli.user_errors import OneLineArgumentParser, reports_user_errors
from drpose.reduction_names import REDUCTION_NAMES


def read_summary(sweep_dir: str | Path) -> list[dict[str, str]]:
    path = Path(sweep_dir) / "summary.csv"
    if not path.is_file():
        raise FileNotFoundError(f"no summary.csv in {sweep_dir} (is it a finished sweep folder?)")
    with path.open() as f:
        return list(csv.DictReader(f))


def _num(v: str | None) -> str:
    try:
        return f"{float(v):.1f}"
    except (TypeError, ValueError):
        return "failed" if v is None else str(v)


def _key(row: dict[str, str], name: str) -> str:
    return row.get(f"sampler.{name}") or row.get(name) or ""


def table5(rows: list[dict[str, str]], metric: str = "mpjpe") -> str:
    """Strategy x (H, K) grid: average = p_agg, aggregate = j_agg; oracle rows labelled as oracle."""
    grid = sorted({(int(_key(r, "H")), int(_key(r, "K"))) for r in rows if _key(r, "H")})
    by = {(int(_key(r, "H")), int(_key(r, "K"))): r for r in rows if _key(r, "H")}
    head = "| strategy | " + " | ".join(f"H={h}, K={k}" for h, k in grid) + " |"
    lines = [head, "|---|" + "---|" * len(grid)]
    names = [(r.table_label, key) for key, r in REDUCTION_NAMES.items()]
    for label, mode in names:
        lines.append(f"| {label} | " + " | ".join(_num(by[g].get(f"{mode}/{metric}")) for g in grid) + " |")
    note = "last sampling step"
    stopped = [m for _, m in names[:2] if any(f"val_stop/{m}/{metric}" in r for r in rows)]
    for label, mode in [n for n in names[:2] if n[1] in stopped]:
        cells = [f"{_num(by[g].get(f'val_stop/{mode}/{metric}'))} (step {by[g].get(f'val_stop/{mode}/step') or '?'})"
                 if by[g].get(f"val_stop/{mode}/{metric}") not in (None, "") else "" for g in grid]
        lines.append(f"| {label}, step chosen on validation | " + " | ".join(cells) + " |")
    if stopped:
        note += ("; 'step chosen on validation': the DDIM step with the lowest validation MPJPE "
                 "(sampler.stop=fit on eval.split=val), applied unchanged to these test poses")
    return "\n".join(lines) + f"\n\n{metric.upper().replace('_', '-')} in mm, action-wise mean, {note}; oracle rows use the ground truth.\n"


def table4(rows: list[dict[str, str]]) -> str:
    """Predictor x refiner ablation at H=1, K=1 (refined = j_agg of one hypothesis)."""
    lines = ["| predictor | refiner | initial MPJPE | refined MPJPE | refined P-MPJPE |", "|---|---|---|---|---|"]
    for r in rows:
        refined = r.get("j_agg/mpjpe") or r.get("initial/mpjpe")
        refined_p = r.get("j_agg/p_mpjpe") or r.get("initial/p_mpjpe")
        lines.append(f"| {r.get('predictor', '')} | {r.get('refiner', '')} | {_num(r.get('initial/mpjpe'))} | "
                     f"{_num(refined)} | {_num(refined_p)} |")
    return "\n".join(lines) + "\n\nmm, action-wise mean; refiner=none rows show the predictor alone.\n"


@reports_user_errors  # a missing folder or file: one error line, exit 2 (the commands' one error path)
def main(argv: list[str] | None = None) -> int:
    parser = OneLineArgumentParser(prog="python -m drpose.reporting.sweep_tables", description=__doc__)
    parser.add_argument("table", choices=["table4", "table5"])
    parser.add_argument("sweep_dir")
    parser.add_argument("--metric", default="mpjpe", help="table5 metric: mpjpe or p_mpjpe")
    parser.add_argument("--plot", default=None, help="table5: also plot j_agg and p_agg error against H and K")
    args = parser.parse_args(argv)
    rows = read_summary(args.sweep_dir)
    print(table5(rows, args.metric) if args.table == "table5" else table4(rows))
    if args.plot and args.table == "table5":
        from drpose.vis.poses import plot_error_vs_hk

        summary = Path(args.sweep_dir) / "summary.csv"
        for mode in ("j_agg", "p_agg"):
            out = Path(args.plot).with_name(f"{Path(args.plot).stem}_{mode}{Path(args.plot).suffix or '.png'}")
            plot_error_vs_hk(summary, metric=f"{mode}/{args.metric}", path=out)
            print(f"plot: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
