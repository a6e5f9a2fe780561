"""The round-2 bench rows on trivial inputs: layout, and the busy child process really runs and is ended."""

from __future__ import annotations

import time

import torch

from drpose.bench.contended_row import bench_contended


def test_contended_row_runs_beside_a_busy_child():
    calls = []
    seen_threads = []

    def fn():
        seen_threads.append(torch.get_num_threads())
        calls.append(1)

    def timer(fns, items):
        out = []
        for f in fns:
            t0 = time.perf_counter()
            f()
            out.append(items / max(time.perf_counter() - t0, 1e-9))
        return out

    before = torch.get_num_threads()
    row = bench_contended(fn, 10, timer, busy_threads=1, settle_s=0.1)
    assert torch.get_num_threads() == before  # restored
    assert len(calls) == 3 and seen_threads[1] == 1 and seen_threads[0] == row["threads"]["all_cores"]
    assert seen_threads[2] == row["threads"]["default"] >= 1
    assert row["default_vs_all_cores"] == row["default_per_s"] / row["all_cores_per_s"]
