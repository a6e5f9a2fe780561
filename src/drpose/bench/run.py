"""One benchmark run: every measurement in order, the machine's description, the comparisons (``bench.json``)."""

from __future__ import annotations

import argparse
import copy
import os
from dataclasses import dataclass, replace
from typing import Any

import torch

from drpose.bench.build import build_data, build_module, compose_config, trainer_settings
from drpose.bench.flops import count_flops
from drpose.bench.measure import (
    bench_bf16,
    bench_pass,
    bench_sampling,
    bench_training,
    profile_refiner,
    refiner_inputs,
    sampling_fn,
)
from drpose.bench.memory import PeakMemory
from drpose.bench.targets import add_comparisons
from drpose.bench.timing import device_name, matmul_gflops, paired_rates

DEFAULT_GRID = ((1, 1), (10, 1), (1, 10), (10, 10))


@dataclass(frozen=True)
class Sizes:
    """Batch sizes and repeat time of one benchmark run (full, or the tiny ``--quick`` mode)."""

    batch: int  # sampling
    scaling_batch: int
    scaling_grid: tuple[tuple[int, int], ...]  # (H, K): H*K x1, x4 (more hypotheses), x4 (more steps)
    pass_batch: int  # one refiner pass, one predictor forward
    train_batch: int
    matmul_n: int
    data_limit: int | None  # rows per synthetic split
    min_time: float  # seconds of repeats per measurement after the warm-up


FULL = Sizes(batch=512, scaling_batch=8, scaling_grid=((10, 10), (40, 10), (10, 40)), pass_batch=1024,
             train_batch=512, matmul_n=2048, data_limit=None, min_time=3.0)
QUICK = Sizes(batch=4, scaling_batch=1, scaling_grid=((2, 2), (8, 2), (2, 8)), pass_batch=64, train_batch=32,
              matmul_n=256, data_limit=32, min_time=0.0)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """All measurements; returns the bench.json content."""
    sizes = replace(QUICK if args.quick else FULL,
                    **{k: getattr(args, k) for k in ("batch", "min_time") if getattr(args, k) is not None})
    device = torch.device(args.device)
    torch.set_num_threads(args.threads)
    memory = PeakMemory(device)
    load_before = os.getloadavg()
    mm = [matmul_gflops(dt, device, sizes.matmul_n, sizes.min_time) for dt in (torch.float32, torch.bfloat16)]
    cfg = compose_config(args, {"batch_size": sizes.train_batch, "limit": sizes.data_limit})
    module = build_module(args, cfg, device)
    args.chunk_rows = args.chunk_rows or int(module.test_sampler["chunk_rows"])
    dm = build_data(cfg)
    test_2d = dm.dataset("test").tensors["pose_2d"].to(device)
    take = lambda n: test_2d[torch.arange(n, device=device) % len(test_2d)]  # noqa: E731
    result: dict[str, Any] = {"machine": {}}

    xp = take(sizes.pass_batch)
    result["predictor"] = {"name": module.cfg["predictor"]["name"],
                           **bench_pass(lambda: module.predictor(xp), len(xp), device, sizes.min_time)}
    inputs = refiner_inputs(module, xp, args.seed)
    result["refiner"] = {"name": module.cfg["refiner"]["name"],
                         **bench_pass(lambda: module.refiner(*inputs), len(xp), device, sizes.min_time)}
    result["refiner_profile"] = profile_refiner(module, inputs, device)

    trained = module if args.ckpt is None else copy.deepcopy(module)  # never train a given checkpoint's weights
    result["training"] = bench_training(trained, dm, trainer_settings(cfg), args.train_epochs, device)

    x = take(sizes.batch)
    sample = dict(chunk_rows=args.chunk_rows, device=device, min_time=sizes.min_time, memory=memory, flops_seen={})
    result["sampling"] = [bench_sampling(module, x, H, K, precision=args.precision, **sample)
                          for H, K in list(DEFAULT_GRID) + args.grid]
    nH, nK = args.naive
    ids = torch.arange(len(x), device=device)
    pair = [sampling_fn(module, x, ids, nH, nK, "fp32", args.chunk_rows, naive=n) for n in (False, True)]
    batched_rate, naive_rate = paired_rates(pair, len(x), device, 2 * sizes.min_time)
    result["naive"] = {"H": nH, "K": nK, "batch": len(x), "poses_per_s": naive_rate,
                       "batched_poses_per_s": batched_rate, "measured": "in alternation with the batched path",
                       "mflop_per_pose": count_flops(sampling_fn(module, x[:1], ids[:1], nH, nK, "fp32",
                                                                 args.chunk_rows, naive=True)) / 1e6}
    xs = take(sizes.scaling_batch)
    result["scaling"] = [bench_sampling(module, xs, H, K, precision="fp32", **sample) for H, K in sizes.scaling_grid]
    for row in result["scaling"]:
        row["poses_x_HK_per_s"] = row["poses_per_s"] * row["H"] * row["K"]  # ~constant if cost is linear in H*K
    result["bf16"] = None
    if not args.no_bf16 and mm[1] is not None:
        bH, bK = args.bf16_hk
        fp32 = [r for r in result["sampling"] if (r["H"], r["K"], r["precision"]) == (bH, bK, "fp32")]
        fp32_rate = (fp32[0] if fp32 else bench_sampling(module, x, bH, bK, precision="fp32", **sample))["poses_per_s"]
        weights = "checkpoint" if args.ckpt else (f"refiner trained {args.train_epochs} epoch(s) by the training "
                                                 "measurement, on a random-weight predictor")
        result["bf16"] = bench_bf16(module, dm, x, bH, bK, fp32_rate, weights, sample)
    mm_end = [matmul_gflops(dt, device, sizes.matmul_n, sizes.min_time) for dt in (torch.float32, torch.bfloat16)]
    result["machine"] = {
        "device": device.type, "device_name": device_name(device), "threads": torch.get_num_threads(),
        "torch": torch.__version__, "cpu_count": os.cpu_count(),
        # The better of the two measurements (start and end of the run): closest to what the machine can do.
        "fp32_matmul_gflops": max(mm[0], mm_end[0]),
        "bf16_matmul_gflops": None if mm[1] is None else max(mm[1], mm_end[1]),
        "matmul_n": sizes.matmul_n, "matmul_runs_gflops": {"fp32": [mm[0], mm_end[0]], "bf16": [mm[1], mm_end[1]]},
        "load_average_before": list(load_before), "load_average_after": list(os.getloadavg()),
    }
    result["peak_memory_mb"] = memory.run_max()
    result["settings"] = {"quick": args.quick, "min_time_s": sizes.min_time, "chunk_rows": args.chunk_rows,
                          "precision": args.precision, "weights": str(args.ckpt) if args.ckpt else "random init",
                          "sampling": "2D -> predictor (flip TTA) -> H x K DDIM refinement (flip TTA), per pose"}
    add_comparisons(result)
    return result
