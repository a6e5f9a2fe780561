"""torch's thread count on a machine whose cores other processes may share (docs/benchmarks.md#threads).

OpenMP threads spin-wait at every barrier: a thread whose core another process holds stalls all the others,
so oversubscribing a busy machine costs several times more than it gains. The default here is the cores
this process may run on (CPU affinity), less those other processes keep busy (the larger of the 1-minute
load average and the runnable tasks now), at least one. ``OMP_NUM_THREADS`` set by the user always wins.
``train.py``, ``eval.py`` and ``predict.py`` apply their ``threads`` setting (default ``auto``) first thing.
A float sum's rounding depends on the thread count, so bit-identical reruns need a pinned count
(``threads=2`` or ``OMP_NUM_THREADS=2``, as ``scripts/reproduce_cmu.sh`` does); results.json records it.
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path

import torch

from drpose.errors import UserError


def available_cores() -> int:
    """Cores this process may run on (CPU affinity where the OS has it)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def busy_cores(samples: int = 5, interval: float = 0.01) -> float:
    """Cores other processes keep busy: max(1-minute load average, runnable tasks now less this one)."""
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
    running = []
    for _ in range(samples):
        try:  # /proc/loadavg: "0.52 0.58 0.59 3/467 12345", field 4 = runnable/total (this reader included)
            running.append(int(Path("/proc/loadavg").read_text().split()[3].split("/")[0]) - 1)
        except (OSError, IndexError, ValueError):
            break
        time.sleep(interval)
    return max(load, statistics.median(running) if running else 0.0)


def default_threads(cores: int | None = None, busy: float | None = None) -> int:
    """``cores`` (default: the affinity) less the busy ones (default: :func:`busy_cores`), rounded, >= 1."""
    cores = available_cores() if cores is None else cores
    busy = busy_cores() if busy is None else busy
    return max(1, min(cores, cores - int(busy + 0.5)))


def apply_thread_default() -> int:
    """Set torch's thread count to :func:`default_threads` unless ``OMP_NUM_THREADS`` is set; returns it."""
    if os.environ.get("OMP_NUM_THREADS"):
        return torch.get_num_threads()
    threads = default_threads()
    torch.set_num_threads(threads)
    return threads


def configure_threads(setting: int | str) -> int:
    """Apply an entry point's ``threads`` setting: ``auto`` (:func:`apply_thread_default`) or a count >= 1."""
    if setting == "auto":
        return apply_thread_default()
    if isinstance(setting, bool) or not isinstance(setting, int) or setting < 1:
        raise UserError(f"threads={setting!r}: expected auto or a number of threads >= 1")
    torch.set_num_threads(setting)
    return setting
