"""torch's thread count on a machine whose cores other processes may share (docs/benchmarks.md#threads).

OpenMP threads spin-wait at every barrier: a thread whose core another process holds stalls all the others,
so oversubscribing a busy machine costs several times more than it gains. The default here is the cores
this process may run on (CPU affinity), less those other processes keep busy (the larger of the 1-minute
load average and the runnable tasks now), at least one. ``OMP_NUM_THREADS`` set by the user always wins.
``train.py``, ``eval.py`` and ``predict.py`` apply their ``threads`` setting (default ``auto``) first thing.
With ``auto`` the choice is made again as the run goes (:func:`retune`, called between batches of a test pass
and of predict.py's lifting): every :data:`RETUNE_SECONDS` the CPU time other processes took since the last
look (the machine's busy time, /proc/stat, less this process's own) gives the cores they keep busy, so a run
started beside a test suite takes the second core back once the suite ends.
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


RETUNE_SECONDS = 5.0


def cpu_seconds(stat: Path = Path("/proc/stat")) -> tuple[float, float] | None:
    """(busy CPU seconds of the whole machine, CPU seconds of this process and its threads), or None where
    /proc/stat is not readable."""
    try:
        fields = [int(v) for v in stat.read_text().splitlines()[0].split()[1:]]
    except (OSError, IndexError, ValueError):
        return None
    busy = sum(fields) - fields[3] - (fields[4] if len(fields) > 4 else 0)  # all but idle and iowait
    own = os.times()
    return busy / os.sysconf("SC_CLK_TCK"), own.user + own.system


class ThreadRetuner:
    """``threads=auto`` decided again between batches: the cores less those other processes kept busy since
    the last look (at most every ``every`` seconds). ``clock`` and ``sample`` (:func:`cpu_seconds`) are
    injectable for tests."""

    def __init__(self, cores: int | None = None, every: float = RETUNE_SECONDS, clock=time.monotonic,
                 sample=cpu_seconds) -> None:
        self.cores = available_cores() if cores is None else cores
        self.every, self.clock, self.sample = every, clock, sample
        self.last_time, self.last = clock(), sample()

    def __call__(self) -> int | None:
        """The new thread count if it changed (set in torch), else None."""
        now = self.clock()
        if self.last is None or now - self.last_time < self.every:
            return None
        current = self.sample()
        if current is None:
            return None
        others = max(0.0, (current[0] - self.last[0]) - (current[1] - self.last[1])) / (now - self.last_time)
        self.last_time, self.last = now, current
        threads = default_threads(self.cores, others)
        if threads == torch.get_num_threads():
            return None
        torch.set_num_threads(threads)
        return threads


_retuner: ThreadRetuner | None = None


def retune() -> int | None:
    """With ``threads=auto`` (and no ``OMP_NUM_THREADS``): :class:`ThreadRetuner` between batches; else nothing."""
    return None if _retuner is None else _retuner()


def configure_threads(setting: int | str) -> int:
    """Apply an entry point's ``threads`` setting: ``auto`` (:func:`apply_thread_default`, then :func:`retune`
    between batches) or a count >= 1 (kept for the whole run)."""
    global _retuner
    _retuner = None
    if setting == "auto":
        threads = apply_thread_default()
        if not os.environ.get("OMP_NUM_THREADS"):
            _retuner = ThreadRetuner()
        return threads
    if isinstance(setting, bool) or not isinstance(setting, int) or setting < 1:
        raise UserError(f"threads={setting!r}: expected auto or a number of threads >= 1")
    torch.set_num_threads(setting)
    return setting
