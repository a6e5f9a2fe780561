"""Timers: items per second of a callable (median over repeats after a warm-up), in alternation for pairs,
the machine's own matrix-multiply rate, and the device's name."""

from __future__ import annotations

import platform
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import torch


def synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def median_rate(fn: Callable[[], Any], items: int, device: torch.device, min_time: float,
                warmup: Callable[[], Any] | None = None) -> float:
    """Items per second of ``fn``: one warm-up call (``warmup``, default ``fn``), then ``fn`` repeated until
    ``min_time`` seconds have passed (at least once); the median over the repeats."""
    (warmup or fn)()
    synchronize(device)
    rates: list[float] = []
    start = time.perf_counter()
    while not rates or time.perf_counter() - start < min_time:
        t0 = time.perf_counter()
        fn()
        synchronize(device)
        rates.append(items / (time.perf_counter() - t0))
    return statistics.median(rates)


def paired_rates(fns: Sequence[Callable[[], Any]], items: int, device: torch.device, min_time: float) -> list[float]:
    """Items per second of each of ``fns``, called in alternation (one warm-up each, then rounds of one call
    of each until ``min_time`` has passed, at least 3 rounds): load drifts hit all alike. Medians."""
    for fn in fns:
        fn()
    synchronize(device)
    rates: list[list[float]] = [[] for _ in fns]
    start = time.perf_counter()
    while len(rates[0]) < 3 or time.perf_counter() - start < min_time:
        for fn, out in zip(fns, rates):
            t0 = time.perf_counter()
            fn()
            synchronize(device)
            out.append(items / (time.perf_counter() - t0))
    return [statistics.median(r) for r in rates]


def matmul_gflops(dtype: torch.dtype, device: torch.device, n: int, min_time: float) -> float | None:
    """GFLOP/s of an (n x n) @ (n x n) product in ``dtype``; None where the device has no such dtype."""
    if dtype == torch.bfloat16 and device.type == "cuda" and not torch.cuda.is_bf16_supported():
        return None
    a, b = (torch.randn(n, n, device=device).to(dtype) for _ in range(2))
    return median_rate(lambda: a @ b, 2 * n**3, device, max(min_time, 0.1)) / 1e9


def device_name(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()
