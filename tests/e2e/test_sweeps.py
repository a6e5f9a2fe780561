"""Hydra sweeps: a 2x2 eval grid writes a 4-row summary; a failing job is marked and the others kept."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest

from drpose.reporting.sweep_tables import read_summary

from conftest import REPO


@pytest.fixture
def tiny_checkpoint(tiny_run) -> str:
    """The session's tiny run, copied for this test (a sweep writes nothing beside it, but stays apart)."""
    return str(tiny_run / "checkpoints" / "refiner" / "refiner.ckpt")


def _sweep(tmp_path, ckpt: str, *grid: str) -> tuple[subprocess.CompletedProcess, list[dict[str, str]]]:
    sweep_dir = tmp_path / "sweep"
    cmd = [sys.executable, str(REPO / "eval.py"), "-m", f"ckpt_path={ckpt}", *grid, "logger=none",
           "eval.figures=0", "trainer.enable_progress_bar=false", f"hydra.sweep.dir={sweep_dir}",
           f"paths.cache_dir={tmp_path / 'cache'}"]
    proc = subprocess.run(cmd, env={**os.environ, "OMP_NUM_THREADS": "1"}, capture_output=True, text=True, timeout=600)
    summary = sweep_dir / "summary.csv"
    rows = list(csv.DictReader(summary.open())) if summary.is_file() else []
    return proc, rows


def test_eval_sweep_writes_summary_and_tables(tmp_path, tiny_checkpoint):
    from drpose.reporting.sweep_tables import table5

    proc, rows = _sweep(tmp_path, tiny_checkpoint, "sampler.H=1,3", "sampler.K=1,2")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(rows) == 4
    assert {(r["sampler.H"], r["sampler.K"]) for r in rows} == {("1", "1"), ("1", "2"), ("3", "1"), ("3", "2")}
    for r in rows:
        assert r["status"] == "completed"
        assert r["H"] == r["sampler.H"] and r["K"] == r["sampler.K"]
        assert float(r["j_agg/mpjpe"]) > 0 and float(r["oracle_p_best/mpjpe"]) > 0
    md = (tmp_path / "sweep" / "summary.md").read_text()
    assert md.count("\n| ") == 4 and "oracle" in md
    # At H=1 every reduction is the single hypothesis.
    h1 = [r for r in rows if r["sampler.H"] == "1"]
    for r in h1:
        assert float(r["p_agg/mpjpe"]) == pytest.approx(float(r["j_agg/mpjpe"]), abs=1e-9)
    text = table5(read_summary(tmp_path / "sweep"))
    assert "| Average (P-Agg) |" in text and "H=3, K=1" in text and "H=3, K=2" in text and "oracle" in text


def test_failing_job_is_marked_and_others_kept(tmp_path, tiny_checkpoint):
    proc, rows = _sweep(tmp_path, tiny_checkpoint, "sampler.H=2,0")
    assert proc.returncode != 0  # the sweep reports the failure...
    by_h = {r["sampler.H"]: r for r in rows}
    assert by_h["2"]["status"] == "completed" and float(by_h["2"]["j_agg/mpjpe"]) > 0  # ...keeps the good job
    assert by_h["0"]["status"] == "failed" and "H" in by_h["0"]["error"]
    # A second sweep into the same folder: its summary holds its own job; the earlier jobs are moved aside.
    again, rows = _sweep(tmp_path, tiny_checkpoint, "sampler.H=3", "sampler.K=1")
    assert again.returncode == 0, again.stderr[-3000:]
    assert [r["sampler.H"] for r in rows] == ["3"]
    (earlier,) = (tmp_path / "sweep").glob("earlier_*")
    assert sorted(r["sampler.H"] for r in read_summary(earlier)) == ["0", "2"]
    assert len([d for d in earlier.iterdir() if d.is_dir()]) == 2
