"""The benchmark's ``contended`` row: sampling beside a deliberately busy second process.

A child process multiplies matrices on ``busy_threads`` threads for the whole measurement (an OpenMP job
such as a training run). The sampling call is then timed in alternation with torch at every core, at one
thread and at :func:`drpose.threads.default_threads` (read while the child runs), so that the cost of
oversubscription and the thread default's choice are measured side by side (docs/benchmarks.md#threads).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import torch

from drpose.threads import available_cores, default_threads

BUSY = "import torch\na = torch.randn(1024, 1024)\nwhile True:\n    a @ a\n"
PairedTimer = Callable[[Sequence[Callable[[], Any]], int], list[float]]


def bench_contended(fn: Callable[[], Any], items: int, timer: PairedTimer, busy_threads: int = 2,
                    settle_s: float = 2.0) -> dict[str, Any]:
    """Items/s of ``fn`` at all cores, one thread and the default, beside a busy child process."""
    env = {**os.environ, "OMP_NUM_THREADS": str(busy_threads)}
    child = subprocess.Popen([sys.executable, "-c", BUSY], env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    before = torch.get_num_threads()
    try:
        time.sleep(settle_s)  # the child is multiplying before the first measurement
        cores, chosen = available_cores(), default_threads()
        counts = {"all_cores": cores, "one_thread": 1, "default": chosen}

        def at(n: int) -> Callable[[], Any]:
            return lambda: (torch.set_num_threads(n), fn())

        rates = timer([at(n) for n in counts.values()], items)
    finally:
        child.kill()
        child.wait()
        torch.set_num_threads(before)
    row = {f"{k}_per_s": r for k, r in zip(counts, rates)}
    return {"busy_process_threads": busy_threads, "threads": counts, **row,
            "default_vs_all_cores": row["default_per_s"] / row["all_cores_per_s"],
            "measured": "in alternation, beside a busy child process"}
