"""Peak memory of a measurement: max RSS on CPU, the CUDA allocator's peak on GPU."""

from __future__ import annotations

import resource
import sys
from pathlib import Path

import torch


class PeakMemory:
    """Peak memory in MB: max RSS (``resource.getrusage``) on CPU, ``torch.cuda.max_memory_allocated`` on GPU.

    ``reset`` starts a new measurement (Linux ``/proc/self/clear_refs`` resets the RSS peak) and keeps the
    run-wide peak; it returns False where the OS cannot reset (then readings are the process peak so far).
    """

    def __init__(self, device: torch.device) -> None:
        self.device = device
        self.run_peak = 0.0

    def current(self) -> float:
        if self.device.type == "cuda":
            return torch.cuda.max_memory_allocated(self.device) / 2**20
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return rss / 2**20 if sys.platform == "darwin" else rss / 2**10  # bytes on macOS, KiB on Linux

    def reset(self) -> bool:
        self.run_peak = max(self.run_peak, self.current())
        if self.device.type == "cuda":
            torch.cuda.reset_peak_memory_stats(self.device)
            return True
        try:
            Path("/proc/self/clear_refs").write_text("5")
            return True
        except OSError:
            return False

    def run_max(self) -> float:
        return max(self.run_peak, self.current())
