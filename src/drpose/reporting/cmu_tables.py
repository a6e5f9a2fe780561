"""Markdown tables of the CMU benchmark from the files one ``make reproduce-cmu`` invocation wrote:
``python -m drpose.reporting.cmu_tables docs/results`` (see docs/results.md).

The folder's ``manifest.txt`` (written afresh by scripts/reproduce_cmu.sh) lists the files of that
invocation, and only those are read, so committed files of earlier runs never mix in; without a manifest
every ``cmu_*`` file of the folder is read (said in the output). File names, per protocol ``kp`` and seed:
``cmu_<kp>_s<seed>_h1k1.json`` (the recipe, ``experiment=cmu``), ``cmu_<kp>_s<seed>_<refiner>.json`` (another
refiner on the same frozen predictor, ``COMPARE=<refiner>``), each with ``_h10k1.json`` (H=10, K=1) and
``_val.csv`` (validation MPJPE of every epoch, the kept one marked) after its name; ``cmu_<kp>_table4_htnet_{sgct_prm,sgct}.json``,
``cmu_<kp>_table5_K<K>.csv``. Rows are labelled with the models each results.json stores (``models``); files
written before that key existed (round 4 and earlier) follow the names of that time: ``h1k1`` is SGCT + PRM.
Helpers for the script: ``--validation RUN_DIR`` prints a run's validation CSV, ``--stage-times RUN_DIR
SECONDS`` its per-stage wall times.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import statistics
from dataclasses import dataclass
from pathlib import Path

from drpose.cli.user_errors import OneLineArgumentParser, reports_user_errors
from drpose.reduction_names import REDUCTION_NAMES
from drpose.reporting.sweep_tables import table4, table5

PROTOCOLS = {"detector": "Detected 2D (headline)", "gt": "Ground-truth 2D",
             # scripts/reproduce_cmu.sh TEMPORAL=1: experiment=cmu_temporal, the TCN over 27 frames (docs/temporal.md)
             "detector-temporal": "Detected 2D, temporal (TCN, 27 frames)",
             "gt-temporal": "Ground-truth 2D, temporal (TCN, 27 frames)"}
PREDICTOR_LABELS = {"dcgct": "DC-GCT", "htnet": "HTNet", "tcn": "TCN"}  # the window: the protocol's title
REFINER_LABELS = {"sgct": "SGCT", "sgct_prm": "SGCT + PRM (DRPose)"}  # also the order of the rows
RECIPE = "h1k1"  # the role (file name part) of each seed's recipe run


def _f(v) -> str:
    return "" if v is None else f"{float(v):.1f}"


def mean_sd(values: list[float]) -> str:
    """``mean ± sample standard deviation`` (one decimal), or the value alone for one seed."""
    if not values:
        return ""
    if len(values) == 1:
        return _f(values[0])
    return f"{statistics.fmean(values):.1f} ± {statistics.stdev(values):.1f}"


class Files:
    """The results files of one invocation (the manifest's), or of the whole folder."""

    def __init__(self, folder: Path, manifest: Path | None = None) -> None:
        self.folder = folder
        manifest = manifest or (folder / "manifest.txt" if (folder / "manifest.txt").is_file() else None)
        if manifest is not None:
            lines = [ln.strip() for ln in manifest.read_text().splitlines()]
            self.names = [ln for ln in lines if ln and not ln.startswith("#")]
            self.notes = [ln[1:].strip() for ln in lines if ln.startswith("#")]
            missing = [n for n in self.names if not (folder / n).is_file()]
            if missing:
                raise FileNotFoundError(f"{manifest} lists files that are not in {folder}: {missing}")
            self.source = f"the files listed in {manifest}"
        else:
            self.names = sorted(p.name for p in folder.glob("cmu_*"))
            self.notes = []
            self.source = f"every cmu_* file in {folder} (no manifest.txt: they may come from several runs)"

    def has(self, name: str) -> bool:
        return name in self.names

    def json(self, name: str) -> dict:
        return json.loads((self.folder / name).read_text())

    def rows(self, name: str) -> list[dict]:
        with (self.folder / name).open() as f:
            return list(csv.DictReader(f))

    def seeds(self, kp: str) -> list[int]:
        found = (re.fullmatch(rf"cmu_{kp}_s(\d+)_h1k1\.json", n) for n in self.names)
        return sorted(int(m.group(1)) for m in found if m)


def selected_val(files: Files, name: str, stage: str) -> float | None:
    """The kept epoch's validation MPJPE of ``stage`` from a run's validation CSV."""
    if not files.has(name):
        return None
    rows = [r for r in files.rows(name) if r["stage"] == stage and r["selected"] == "1"]
    return float(rows[0]["val_mpjpe"]) if rows else None


@dataclass(frozen=True)
class Run:
    """One trained refiner of a seed: ``role`` is its file name part (``h1k1``: the recipe; else its refiner)."""

    kp: str
    seed: int
    role: str
    result: dict
    predictor: str
    refiner: str

    def name(self, suffix: str) -> str:
        """The run's file with ``suffix``: ``.json``, ``_val.csv``, ``_h10k1.json`` or ``_per_action.csv``."""
        if suffix == "_h10k1.json" and self.role == RECIPE:
            return f"cmu_{self.kp}_s{self.seed}_h10k1.json"
        return f"cmu_{self.kp}_s{self.seed}_{self.role}{suffix}"

    @property
    def predictor_label(self) -> str:
        return PREDICTOR_LABELS.get(self.predictor, self.predictor)

    @property
    def label(self) -> str:
        return f"{self.predictor_label} + {REFINER_LABELS.get(self.refiner, self.refiner)}"


def stored_models(result: dict, role: str, kp: str) -> tuple[str, str]:
    """(predictor, refiner) of a results file: its ``models``; for files written before results.json stored
    them, the names scripts/reproduce_cmu.sh gave then (``h1k1``: DC-GCT or, temporal, TCN + SGCT + PRM)."""
    if "models" in result:
        return result["models"]["predictor"], result["models"]["refiner"]
    return ("tcn" if kp.endswith("-temporal") else "dcgct"), ("sgct_prm" if role == RECIPE else role)


def seed_runs(files: Files, kp: str, seed: int) -> dict[str, Run]:
    """{refiner: Run} of one seed: the recipe and every refiner trained beside it on its frozen predictor."""
    runs: dict[str, Run] = {}
    for role in (RECIPE, *REFINER_LABELS):
        name = f"cmu_{kp}_s{seed}_{role}.json"
        if not files.has(name):
            continue
        result = files.json(name)
        predictor, refiner = stored_models(result, role, kp)
        if role != RECIPE and refiner != role:
            raise ValueError(f"{files.folder}/{name}: its results.json stores refiner {refiner!r}, its name says {role!r}")
        if refiner in runs:
            raise ValueError(f"{files.folder}: seed {seed} of protocol {kp} has two runs of refiner {refiner!r} "
                             f"({runs[refiner].name('.json')} and {name})")
        runs[refiner] = Run(kp, seed, role, result, predictor, refiner)
    initial = {round(r.result["initial/mpjpe"], 9) for r in runs.values()}
    if len(initial) > 1:
        raise ValueError(f"{files.folder}: seed {seed} of protocol {kp}: its refiners were trained on different "
                         f"initial predictors (initial MPJPE {sorted(initial)})")
    order = list(REFINER_LABELS)
    return dict(sorted(runs.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order)))


def headline(files: Files, kp: str) -> str:
    """The initial predictor and each refiner at H=1, K=1 over the seeds: mean ± sd (frame-wise mean in brackets)."""
    seeds = files.seeds(kp)
    runs = {s: seed_runs(files, kp, s) for s in seeds}
    recipe = runs[seeds[0]]
    first = next(r for r in recipe.values() if r.role == RECIPE)
    lines = [f"H=1, K=1, {first.result['n_samples']} test poses, seeds {' '.join(map(str, seeds))}; the recipe "
             f"(`cmu_{kp}_s<seed>_h1k1.json`): {first.label}", "",
             "| model | MPJPE | P-MPJPE | validation MPJPE (selection) | seeds |", "|---|---|---|---|---|"]
    rows = [(f"{first.predictor_label} (initial predictor)", "initial", "predictor", {s: by[first.refiner] for s, by in runs.items() if first.refiner in by})]
    refiners = list(dict.fromkeys(ref for by in runs.values() for ref in by))
    rows += [(next(by[ref] for by in runs.values() if ref in by).label, "j_agg", "refiner",
              {s: by[ref] for s, by in runs.items() if ref in by}) for ref in refiners]
    per_seed: dict[str, dict[int, float]] = {}
    for label, mode, stage, have in rows:
        get = lambda key: [run.result[key] for run in have.values()]  # noqa: E731
        val = [v for run in have.values() if (v := selected_val(files, run.name("_val.csv"), stage)) is not None]
        per_seed[label] = {s: run.result[f"{mode}/mpjpe"] for s, run in have.items()}
        lines.append(f"| {label} | {mean_sd(get(f'{mode}/mpjpe'))} ({mean_sd(get(f'{mode}/mpjpe_framewise'))}) | "
                     f"{mean_sd(get(f'{mode}/p_mpjpe'))} ({mean_sd(get(f'{mode}/p_mpjpe_framewise'))}) | "
                     f"{mean_sd(val)} | {len(have)} |")
    lines += ["", "mm; action-wise mean over the test categories, frame-wise mean in brackets; mean ± sample "
              "standard deviation over the seeds. Validation: the kept epoch's val/mpjpe (cmu_<kp>_s<seed>*_val.csv).", ""]
    if len(seeds) > 1:
        lines += ["Paired differences over the seeds (same seed, same frozen predictor), MPJPE:", "",
                  "| difference | per seed | mean ± sd |", "|---|---|---|"]
        labels = [row[0] for row in rows]
        pairs = [(a, labels[0]) for a in labels[1:]] + [(labels[j], labels[i]) for i in range(1, len(labels))
                                                          for j in range(i + 1, len(labels))]
        for a, b in pairs:
            common = sorted(set(per_seed[a]) & set(per_seed[b]))
            if len(common) > 1:
                d = [per_seed[a][s] - per_seed[b][s] for s in common]
                lines.append(f"| {a} − {b} | {' '.join(f'{v:+.1f}' for v in d)} | {mean_sd(d)} |")
        lines.append("")
    return "\n".join(lines) + "\n"


def smoothness(files: Files, kp: str) -> str:
    """MPJPE, MPJVE and acceleration error at H=1, K=1 over the seeds (initial and refined): the temporal
    comparison of issue 25 (docs/temporal.md); empty where the files predate the smoothness metrics."""
    seeds = [s for s in files.seeds(kp) if "p_agg/mpjve" in files.json(f"cmu_{kp}_s{s}_h1k1.json")]
    if not seeds:
        return ""
    runs = [files.json(f"cmu_{kp}_s{s}_h1k1.json") for s in seeds]
    recipe = next(r for r in seed_runs(files, kp, seeds[0]).values() if r.role == RECIPE)
    lines = [f"Smoothness at H=1, K=1, seeds {' '.join(map(str, seeds))} (root-relative, within each clip and camera):",
             "", "| model | MPJPE (mm) | MPJVE (mm/frame) | acceleration error (mm/frame²) |", "|---|---|---|---|"]
    for mode, label in (("initial", f"initial predictor ({recipe.predictor_label})"), ("p_agg", f"refined ({recipe.label})")):
        get = lambda m: [r[f"{mode}/{m}"] for r in runs]  # noqa: E731
        lines.append(f"| {label} | {mean_sd(get('mpjpe'))} | {mean_sd(get('mpjve'))} | {mean_sd(get('accel_error'))} |")
    lines += ["", "Action-wise means, mean ± sd over the seeds.", ""]
    return "\n".join(lines) + "\n"


def multi_hypothesis(files: Files, kp: str) -> str:
    """Each refiner at H=10, K=1 on the full test set over the seeds (its ``_h10k1.json``): every reduction."""
    out = []
    by_seed = [seed_runs(files, kp, s) for s in files.seeds(kp)]
    for ref in dict.fromkeys(ref for by in by_seed for ref in by):
        runs = [by[ref] for by in by_seed if ref in by and files.has(by[ref].name("_h10k1.json"))]
        if not runs:
            continue
        results = [files.json(run.name("_h10k1.json")) for run in runs]
        lines = [f"{runs[0].label} at H=10, K=1, {results[0]['n_samples']} test poses, seeds "
                 f"{' '.join(str(run.seed) for run in runs)}:", "", "| reduction | MPJPE | P-MPJPE | per seed |", "|---|---|---|---|"]
        for key, name in REDUCTION_NAMES.items():
            if f"{key}/mpjpe" not in results[0]:
                continue
            get = lambda m: [r[f"{key}/{m}"] for r in results]  # noqa: E731
            label = f"*{name.table_label}*" if name.oracle else name.table_label
            lines.append(f"| {label} | {mean_sd(get('mpjpe'))} ({mean_sd(get('mpjpe_framewise'))}) | {mean_sd(get('p_mpjpe'))} | "
                         f"{' / '.join(f'{v:.1f}' for v in get('mpjpe'))} |")
        lines += ["", "Last sampling step; oracle rows pick hypotheses with the ground truth (upper bounds, not results).", ""]
        out.append("\n".join(lines) + "\n")
    return "\n".join(out)


def per_category(files: Files, kp: str, seed: int) -> str:
    rows = files.rows(f"cmu_{kp}_s{seed}_h1k1_per_action.csv")
    lines = [f"Per category (seed {seed}):", "", "| category | poses | initial MPJPE | refined MPJPE |", "|---|---|---|---|"]
    lines += [f"| {r['action']} | {r['n']} | {_f(r.get('initial/mpjpe'))} | {_f(r.get('j_agg/mpjpe'))} |" for r in rows]
    return "\n".join(lines) + "\n"


def ablation_rows(files: Files, kp: str, seed: int) -> list[dict]:
    """Table 4 rows; refiner=none is the frozen predictor of that predictor's runs (the same in each)."""
    htnet = {ref: f"cmu_{kp}_table4_htnet_{ref}.json" for ref in ("sgct", "sgct_prm")}
    groups = {"dcgct": {ref: run.result for ref, run in seed_runs(files, kp, seed).items() if run.predictor == "dcgct"},
              "htnet": {ref: files.json(name) for ref, name in htnet.items() if files.has(name)}}
    rows = []
    for pred, found in groups.items():
        if not found:
            continue
        initial = {run["initial/mpjpe"] for run in found.values()}
        if max(initial) - min(initial) > 1e-6:
            raise ValueError(f"{files.folder}: the {pred} runs of protocol {kp} have different initial predictors "
                             f"(initial MPJPE {sorted(initial)}); Table 4 needs one frozen predictor per row group")
        first = next(iter(found.values()))
        rows.append({"predictor": pred, "refiner": "none", "initial/mpjpe": first["initial/mpjpe"],
                     "initial/p_mpjpe": first["initial/p_mpjpe"]})
        rows += [{"predictor": pred, "refiner": ref, **run} for ref, run in found.items()]
    return rows


def timing(files: Files) -> str:
    if not files.has("reproduce_timing.csv"):
        return ""
    rows = files.rows("reproduce_timing.csv")
    lines = ["Wall time of each stage (reproduce_timing.csv):", "", "| protocol | seed | run | stage | minutes |",
             "|---|---|---|---|---|"]
    lines += [f"| {r['protocol']} | {r['seed']} | {r['run']} | {r['stage']} | {float(r['seconds']) / 60:.1f} |" for r in rows]
    return "\n".join(lines) + "\n"


def tables(files: Files) -> str:
    out = [f"Built from {files.source}.", *(f"- {n}" for n in files.notes), ""]
    for kp, label in PROTOCOLS.items():
        seeds = files.seeds(kp)
        if not seeds:
            continue
        out += [f"## {label}", "", headline(files, kp), smoothness(files, kp), multi_hypothesis(files, kp),
                per_category(files, kp, seeds[0])]
        ablation = ablation_rows(files, kp, seeds[0])
        if any(r["predictor"] == "htnet" for r in ablation):
            out += [f"Table 4 ablation ({label}), H=1, K=1, full test set, seed {seeds[0]}:", "", table4(ablation)]
        for k in (1, 100):
            name = f"cmu_{kp}_table5_K{k}.csv"
            if files.has(name):
                rows = files.rows(name)
                n = rows[0].get("n_samples", "?") if rows else "?"
                out += [f"Table 5, K={k}, on {n} evenly spaced test poses (fixed subset), seed {seeds[0]}:", "", table5(rows)]
    out.append(timing(files))
    return "\n".join(out)


def validation_csv(run_dir: Path) -> str:
    """stage,epoch,val_mpjpe,selected rows from a run's csv/<stage>/metrics.csv and results.json."""
    selection = json.loads((run_dir / "results.json").read_text()).get("selection", {})
    lines = ["stage,epoch,val_mpjpe,selected"]
    for stage in ("predictor", "refiner"):
        path = run_dir / "csv" / stage / "metrics.csv"
        if not path.is_file():
            continue
        kept = (selection.get(stage) or {}).get("epoch")
        with path.open() as f:
            for r in csv.DictReader(f):
                if r.get("val/mpjpe"):
                    epoch = int(r["epoch"]) + 1  # Lightning counts from 0
                    lines.append(f"{stage},{epoch},{float(r['val/mpjpe']):.4f},{int(epoch == kept)}")
    return "\n".join(lines) + "\n"


def stage_times(run_dir: Path, total: float) -> str:
    """stage,seconds rows: each trained stage (results.json) and the rest (data, test, export)."""
    wall = json.loads((run_dir / "results.json").read_text()).get("training_wall_time_s", {})
    rows = [(k, v) for k, v in wall.items() if v is not None]
    rows.append(("test and setup", round(total - sum(v for _, v in rows), 1)))
    return "".join(f"{k},{v}\n" for k, v in rows)


@reports_user_errors  # a missing folder or file: one error line, exit 2 (the commands' one error path)
def main(argv: list[str] | None = None) -> int:
    parser = OneLineArgumentParser(prog="python -m drpose.reporting.cmu_tables", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", nargs="?", help="results folder (tables)")
    parser.add_argument("--manifest", type=Path, default=None, help="file list (default <folder>/manifest.txt)")
    parser.add_argument("--validation", type=Path, metavar="RUN_DIR", help="print a run's validation CSV")
    parser.add_argument("--stage-times", nargs=2, metavar=("RUN_DIR", "SECONDS"), help="print per-stage wall times")
    args = parser.parse_args(argv)
    if args.validation:
        print(validation_csv(args.validation), end="")
    elif args.stage_times:
        print(stage_times(Path(args.stage_times[0]), float(args.stage_times[1])), end="")
    elif args.folder:
        print(tables(Files(Path(args.folder), args.manifest)))
    else:
        parser.error("give a results folder, --validation RUN_DIR or --stage-times RUN_DIR SECONDS")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
