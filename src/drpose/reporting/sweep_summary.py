"""Hydra callback: after every job of a sweep (and at its end), rewrite ``summary.csv`` and ``summary.md``
in the sweep folder, one row per job: its overrides, its status, then every metric of its results.json.
A failed job is marked ``failed`` (with the error) and the other jobs' rows are kept."""

from __future__ import annotations

import json
import logging
from datetime import datetime
from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn, JobStatus
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from drpose.io import atomic_write_json, atomic_write_text, csv_text

log = logging.getLogger("drpose")
STATUS_FILE = "job_status.json"


def _overrides(job_dir: Path) -> dict[str, str]:
    path = job_dir / ".hydra" / "overrides.yaml"
    if not path.is_file():
        return {}
    items = OmegaConf.to_container(OmegaConf.load(path)) or []
    return dict(item.split("=", 1) if "=" in item else (item, "") for item in items)


def collect_rows(sweep_dir: Path) -> list[dict[str, Any]]:
    """One row per job folder (``<num>_<overrides>``) of a sweep, in job order."""
    rows = []
    jobs = [d for d in sweep_dir.iterdir() if d.is_dir() and (d / ".hydra").is_dir()]
    for job in sorted(jobs, key=lambda d: int(d.name.split("_")[0]) if d.name.split("_")[0].isdigit() else 1 << 30):
        row: dict[str, Any] = {"job": job.name.split("_")[0], **_overrides(job)}
        status = json.loads((job / STATUS_FILE).read_text()) if (job / STATUS_FILE).is_file() else {}
        results = job / "results.json"
        if results.is_file():
            row["status"] = status.get("status", "completed")
            metrics = json.loads(results.read_text())
            row.update({k: v for k, v in metrics.items() if isinstance(v, (int, float)) or v is None})
        else:
            row["status"] = status.get("status", "running or lost")
            if "error" in status:
                row["error"] = status["error"]
        rows.append(row)
    return rows


def _fmt(v: Any) -> str:
    return f"{v:.2f}" if isinstance(v, float) else ("" if v is None else str(v))


def write_summary(sweep_dir: Path) -> list[dict[str, Any]]:
    rows = collect_rows(sweep_dir)
    if not rows:
        return rows
    keys = list(dict.fromkeys(k for r in rows for k in r))
    atomic_write_text(sweep_dir / "summary.csv", csv_text(rows))
    md = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    md += ["| " + " | ".join(_fmt(r.get(k)) for k in keys) + " |" for r in rows]
    note = ("\nPlain metric names are action-wise means, `_framewise` frame-wise; `oracle_*` columns pick "
            "hypotheses with the ground truth (oracle upper bounds).\n")
    atomic_write_text(sweep_dir / "summary.md", "\n".join(md) + "\n" + note)
    return rows


class SweepSummaryCallback(Callback):
    """Writes the sweep summary after each job, so a failing job never loses the others' results.

    Job folders of an earlier sweep with the same ``hydra.sweep.dir`` are moved, with their summary, into
    ``earlier_<time>/`` inside it when the sweep starts: one summary never mixes two sweeps, nothing is lost.
    """

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        if not sweep_dir.is_dir():
            return
        earlier = [d for d in sweep_dir.iterdir() if d.is_dir() and (d / ".hydra").is_dir()]
        if not earlier:
            return
        keep = sweep_dir / f"earlier_{datetime.now():%Y-%m-%d_%H-%M-%S-%f}"
        keep.mkdir()
        for path in earlier + [sweep_dir / n for n in ("summary.csv", "summary.md") if (sweep_dir / n).is_file()]:
            path.rename(keep / path.name)
        log.warning("hydra.sweep.dir=%s held %d job folder(s) of an earlier sweep: moved to %s", sweep_dir,
                    len(earlier), keep)

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        if config.hydra.mode is None or config.hydra.mode.name != "MULTIRUN":
            return
        job_dir = Path(config.hydra.runtime.output_dir)
        status: dict[str, Any] = {"status": "completed" if job_return.status == JobStatus.COMPLETED else "failed"}
        if job_return.status == JobStatus.FAILED:
            status["error"] = f"{type(job_return._return_value).__name__}: {job_return._return_value}"[:500]
            log.error("sweep job %s failed: %s", job_dir.name, status["error"])
        atomic_write_json(job_dir / STATUS_FILE, status)
        write_summary(Path(config.hydra.sweep.dir))

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        rows = write_summary(Path(config.hydra.sweep.dir))
        log.info("sweep summary (%d jobs): %s", len(rows), Path(config.hydra.sweep.dir) / "summary.md")
