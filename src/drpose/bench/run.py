"""One benchmark run: every measurement in order, the machine's description, the comparisons (``bench.json``)."""

from __future__ import annotations

import argparse
import copy
import os
from dataclasses import dataclass, replace
from typing import Any

import torch

from drpose.bench.build import (
    REAL_DATA_LIMIT,
    build_data,
    compose_config,
    data_choice,
    load_trained,
    random_module,
    trainer_settings,
)
from drpose.bench.contended_row import bench_contended
from drpose.bench.eval_row import bench_eval
from drpose.bench.export_row import bench_export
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
from drpose.bench.temporal_row import bench_temporal, temporal_module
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
    accuracy_poses: int  # test poses of the bf16 MPJPE check
    eval_poses: int  # test poses of the eval row
    export_batch: int  # poses of the export row
    temporal_frames: int  # frames of the temporal row's sequence


FULL = Sizes(batch=512, scaling_batch=8, scaling_grid=((10, 10), (40, 10), (10, 40)), pass_batch=1024,
             train_batch=512, matmul_n=2048, data_limit=None, min_time=3.0, accuracy_poses=512, eval_poses=512,
             export_batch=64, temporal_frames=1024)
QUICK = Sizes(batch=4, scaling_batch=1, scaling_grid=((2, 2), (8, 2), (2, 8)), pass_batch=64, train_batch=32,
              matmul_n=256, data_limit=32, min_time=0.0, accuracy_poses=8, eval_poses=8, export_batch=2,
              temporal_frames=16)


def sampling_row(rows: list[dict[str, Any]], H: int, K: int, compile: bool) -> dict[str, Any] | None:
    """The fp32 sampling row of (H, K), eager or compiled, if the run measured it."""
    found = [r for r in rows if (r["H"], r["K"], r["precision"], r["compile"]) == (H, K, "fp32", compile)]
    return found[0] if found else None


def run(args: argparse.Namespace) -> dict[str, Any]:
    """All measurements; returns the bench.json content."""
    sizes = replace(QUICK if args.quick else FULL,
                    **{k: getattr(args, k) for k in ("batch", "min_time") if getattr(args, k) is not None})
    device = torch.device(args.device)
    torch.set_num_threads(args.threads)
    memory = PeakMemory(device)
    load_before = os.getloadavg()
    mm = [matmul_gflops(dt, device, sizes.matmul_n, sizes.min_time) for dt in (torch.float32, torch.bfloat16)]
    trained = load_trained(args.ckpt) if args.ckpt is not None else None  # loaded once
    data, data_overrides = data_choice(args.data, trained.cfg.get("data", {}) if trained is not None else {})
    limit = sizes.data_limit if data == "synthetic" else min(sizes.data_limit or REAL_DATA_LIMIT, REAL_DATA_LIMIT)
    cfg = compose_config(args, data, {**data_overrides, "batch_size": sizes.train_batch, "limit": limit})
    module = (trained if trained is not None else random_module(args, cfg)).to(device)
    args.chunk_rows = args.chunk_rows or int(module.sampler["chunk_rows"])
    dm = build_data(cfg)
    test = {k: dm.dataset("test").tensors[k].to(device) for k in ("pose_2d", "pose_3d", "index", "camera")}
    cycled = lambda n: torch.arange(n, device=device) % len(test["pose_2d"])  # noqa: E731  (rows 0..n-1, repeated)
    take = lambda n: test["pose_2d"][cycled(n)]  # noqa: E731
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
    bH, bK = args.bf16_hk
    compiled = [] if args.no_compile else [bench_sampling(module, x, bH, bK, precision="fp32", compile=True, **sample)]
    result["sampling"] += compiled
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
    fp32_rows = {False: sampling_row(result["sampling"], bH, bK, False)
                 or bench_sampling(module, x, bH, bK, precision="fp32", **sample)}
    if compiled:
        fp32_rows[True] = compiled[0]
    result["bf16"] = None
    if not args.no_bf16 and mm[1] is not None:
        weights = str(args.ckpt) if args.ckpt else (f"refiner trained {args.train_epochs} epoch(s) by the training "
                                                    "measurement, on a random-weight predictor")
        rows = torch.linspace(0, len(test["pose_2d"]) - 1, min(sizes.accuracy_poses, len(test["pose_2d"]))).long()
        subset = {k: v[rows.to(device)] for k, v in test.items()}
        poses = f"{len(rows)} evenly spaced test poses of data={data}" + (
            f" (keypoints={cfg.data.keypoints})" if "keypoints" in cfg.data else "")
        result["bf16"] = bench_bf16(module, subset, x, bH, bK, fp32_rows, weights, poses, sample)
    eval_cfg = compose_config(args, data, {**data_overrides, "batch_size": sizes.train_batch,
                                           "limit": sizes.eval_poses})
    result["eval"] = bench_eval(module, build_data(eval_cfg), bH, bK, device)
    result["eval"]["vs_sampling"] = result["eval"]["poses_per_s"] / fp32_rows[False]["poses_per_s"]
    timer = lambda fns, items: paired_rates(fns, items, device, sizes.min_time)  # noqa: E731
    result["export"] = {"skipped": "--no-export"} if args.no_export else (
        {"skipped": "the exported runner is CPU only (onnxruntime CPU provider)"} if device.type != "cpu" else
        bench_export(module, take(sizes.export_batch), torch.arange(sizes.export_batch, device=device), bH, bK,
                     timer, torch.get_num_threads()))
    tcn = compose_config(argparse.Namespace(**{**vars(args), "predictor": "tcn"}), data, data_overrides).predictor
    result["temporal"] = bench_temporal(temporal_module(module, tcn, args.seed), take(sizes.temporal_frames),
                                        test["camera"][cycled(sizes.temporal_frames)], args.chunk_rows, device,
                                        sizes.min_time)
    cH, cK = args.contended_hk
    result["contended"] = {"H": cH, "K": cK, "batch": len(x), **bench_contended(
        sampling_fn(module, x, ids, cH, cK, "fp32", args.chunk_rows), len(x), timer)}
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
                          "data": data, "data_limit": limit, "condition": module.condition,
                          "sampling": "2D -> predictor (flip TTA) -> H x K DDIM refinement (flip TTA), per pose"}
    add_comparisons(result)
    return result
