"""``python -m drpose.bench``: sampling, training and predictor throughput, FLOPs, memory and bf16 (SPEC 6, 10).

Every rate is the median over repeats after a warm-up. The machine's own matrix-multiply rate is measured in
the same process, so each figure is also a fraction of what this hardware does, and the public code's
figures of SPEC section 10 give ratios. Writes ``bench.json`` (layout in docs/benchmarks.md) and prints a
table. The models are the repository's configs (``conf/predictor``, ``conf/refiner``, ...) with random
weights, or a trained ``--ckpt``; the inputs are the embedded synthetic dataset (``conf/data/synthetic``).
"""

from __future__ import annotations

import argparse
import copy
import logging
import os
import platform
import resource
import statistics
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.utils import instantiate
from lightning.fabric.utilities.warnings import PossibleUserWarning
from omegaconf import DictConfig, OmegaConf
from torch.profiler import ProfilerActivity, profile
from torch.utils.flop_counter import FlopCounterMode, addmm_flop, sdpa_backward_flop_count, sdpa_flop_count

import drpose.config  # noqa: F401  (registers the resolvers the configs use)
from drpose.diffusion.reduction import average
from drpose.diffusion.refine import refine_naive
from drpose.io import atomic_write_json
from drpose.lit.drpose_module import DRPoseModule
from drpose.locations import conf_dir
from drpose.metrics.functional import mpjpe
from drpose.runner import load_drpose

DEFAULT_GRID = ((1, 1), (10, 1), (1, 10), (10, 10))
# SPEC section 10: the public code on this kind of machine (2 CPU cores, fp32, 2 threads, flip TTA on), as
# (rate, batch); DC-GCT is quoted as 1,000-1,300 poses/s, the middle is used. Ratios need the same batch.
PUBLIC_CODE = {
    "sampling_H1_K1": (300.0, 512), "sampling_H10_K1": (45.0, 512), "sampling_H1_K10": (57.0, 512),
    "sampling_H10_K10": (4.8, 512), "training": (250.0, 512), "refiner_pass": (1100.0, 1024),
    "predictor": (1150.0, 1024),
}
# The targets: sampling H=10, K=10 at >= 3x the public code, the refiner at >= 35% of the fp32
# matmul rate, refiner training at >= 750 samples/s.
# "Refiner at 35%" is checked twice: one plain refiner pass, and the H=10, K=10 sampler in dense FLOPs.
TARGETS = {"sampling_H10_K10": 3 * PUBLIC_CODE["sampling_H10_K10"][0], "refiner_fraction_of_fp32_matmul": 0.35,
           "sampling_H10_K10_dense_fraction_of_fp32_matmul": 0.35, "training": 750.0}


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


def parse_grid(text: str) -> list[tuple[int, int]]:
    """``"200x100,10x10"`` -> ``[(200, 100), (10, 10)]`` (H hypotheses x K steps, both >= 1)."""
    pairs = []
    for item in text.split(","):
        parts = item.strip().lower().split("x")
        if len(parts) != 2 or not all(p.isdigit() and int(p) >= 1 for p in parts):
            raise ValueError(f"--grid: expected HxK pairs of positive integers like 200x100, got {item.strip()!r}")
        pairs.append((int(parts[0]), int(parts[1])))
    return pairs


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


def _cpu_attention_flops(query, key, value, *args: Any, out_shape: Any = None, **kwargs: Any) -> int:
    return sdpa_flop_count(query, key, value)


def _cpu_attention_backward_flops(grad_out, query, key, value, *args: Any, out_shape: Any = None, **kwargs: Any) -> int:
    return sdpa_backward_flop_count(grad_out, query, key, value)


def _addmm_inplace_flops(self, a, b, *args: Any, out_shape: Any = None, **kwargs: Any) -> int:
    return addmm_flop(self, a, b)


# FlopCounterMode's registry (torch 2.13) lacks the CPU flash-attention kernels (counted as SDPA is) and the
# in-place addmm_ of the refiner's Chebyshev convolutions (counted as addmm).
MISSING_FLOP_FORMULAS = {
    torch.ops.aten._scaled_dot_product_flash_attention_for_cpu: _cpu_attention_flops,
    torch.ops.aten._scaled_dot_product_flash_attention_for_cpu_backward: _cpu_attention_backward_flops,
    torch.ops.aten.addmm_: _addmm_inplace_flops,
}


def flop_counter() -> FlopCounterMode:
    return FlopCounterMode(display=False, custom_mapping=MISSING_FLOP_FORMULAS)


def count_flops(fn: Callable[[], Any]) -> int:
    """FLOPs of one call of ``fn`` as ``FlopCounterMode`` counts them (matmul-like ops and attention)."""
    with flop_counter() as counter:
        fn()
    return counter.get_total_flops()


def matmul_gflops(dtype: torch.dtype, device: torch.device, n: int, min_time: float) -> float | None:
    """GFLOP/s of an (n x n) @ (n x n) product in ``dtype``; None where the device has no such dtype."""
    if dtype == torch.bfloat16 and device.type == "cuda" and not torch.cuda.is_bf16_supported():
        return None
    a, b = (torch.randn(n, n, device=device).to(dtype) for _ in range(2))
    return median_rate(lambda: a @ b, 2 * n**3, device, max(min_time, 0.1)) / 1e9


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


def load_yaml(conf_dir: Path, group: str, name: str) -> DictConfig:
    path = conf_dir / group / f"{name}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"bench: config file {path} not found ({group}={name}; set --conf-dir)")
    return OmegaConf.load(path)


def build_module(args: argparse.Namespace, device: torch.device) -> DRPoseModule:
    """A DRPoseModule from ``--ckpt``, or with random weights from the repository's default configs."""
    if args.ckpt is not None:
        module, _ = load_drpose(args.ckpt)
        if module.refiner is None:
            raise ValueError(f"--ckpt {args.ckpt}: a predictor-only checkpoint; the benchmark needs a refiner "
                             "checkpoint (refiner.ckpt or a refiner-stage Lightning checkpoint)")
        return module.to(device).eval()
    conf = Path(args.conf_dir)
    plain = lambda group, name: OmegaConf.to_container(load_yaml(conf, group, name), resolve=True)  # noqa: E731
    train = OmegaConf.load(conf / "train.yaml")
    cfg = {
        "predictor": plain("predictor", args.predictor), "refiner": plain("refiner", args.refiner),
        "diffusion": plain("diffusion", "cosine"), "sampler": plain("sampler", "default"),
        "optim": OmegaConf.to_container(train.optim),
        "stages": {"refiner": OmegaConf.to_container(train.stages.refiner)},
    }
    torch.manual_seed(args.seed)
    return DRPoseModule(cfg).to(device).eval()


def build_data(args: argparse.Namespace, sizes: Sizes) -> L.LightningDataModule:
    """The embedded synthetic dataset exactly as ``data=synthetic`` configures it (batch and limit set here)."""
    conf = Path(args.conf_dir)
    cfg = OmegaConf.create({"paths": load_yaml(conf, "paths", "default"), "data": load_yaml(conf, "data", "synthetic")})
    cfg.data.batch_size, cfg.data.limit, cfg.data.seed = sizes.train_batch, sizes.data_limit, args.seed
    if args.cache_dir is not None:
        cfg.data.cache_dir = str(args.cache_dir)
    dm = instantiate(cfg.data)
    dm.setup()
    return dm


def sampling_fn(module: DRPoseModule, x: torch.Tensor, ids: torch.Tensor, H: int, K: int, precision: str,
                chunk_rows: int, naive: bool = False) -> Callable[[], torch.Tensor]:
    """End to end from 2D: the predictor with flip TTA, then H x K refinement with flip TTA (SPEC 6)."""
    def run() -> torch.Tensor:
        with torch.inference_mode():
            initial = module.initial(x)  # (B, 17, 3)
            if naive:
                s = module.test_sampler
                return refine_naive(module.refiner, x, initial, module.diffusion, H=H, K=K, eta=s["eta"], flip=True,
                                    seed=s["seed"], sample_ids=ids)
            batch = {"pose_2d": x, "index": ids}
            return module.hypotheses(batch, initial, H=H, K=K, flip=True, precision=precision,
                                     chunk_rows=chunk_rows)[0]  # (B, H, 17, 3)
    return run


def bench_sampling(module: DRPoseModule, x: torch.Tensor, H: int, K: int, *, precision: str, chunk_rows: int,
                   device: torch.device, min_time: float, memory: PeakMemory, flops_seen: dict[tuple, int],
                   naive: bool = False) -> dict[str, Any]:
    """Poses/s of one (H, K) at batch len(x) (warm-up: the same rows with K=1), FLOPs counted on one pose
    (rows are independent, so FLOPs are linear in the batch; ``flops_seen`` keeps the counts of this run)."""
    ids = torch.arange(len(x), device=device)
    make = lambda n, k: sampling_fn(module, x[:n], ids[:n], H, k, precision, chunk_rows, naive)  # noqa: E731
    key = (H, K, precision, naive)
    if key not in flops_seen:
        flops_seen[key] = count_flops(make(1, K))
    flops = flops_seen[key]
    resettable = memory.reset()
    rate = median_rate(make(len(x), K), len(x), device, min_time, warmup=make(len(x), 1))
    return {"H": H, "K": K, "batch": len(x), "flip": True, "precision": precision, "poses_per_s": rate,
            "mflop_per_pose": flops / 1e6, "gflops": rate * flops / 1e9,
            "peak_memory_mb": memory.current() if resettable else None}


def bench_pass(fn: Callable[[], Any], rows: int, device: torch.device, min_time: float) -> dict[str, Any]:
    """Poses/s, FLOPs per pose and GFLOP/s of one network pass over ``rows`` poses."""
    with torch.inference_mode():
        flops = count_flops(fn)
        rate = median_rate(fn, rows, device, min_time)
    return {"batch": rows, "poses_per_s": rate, "mflop_per_pose": flops / rows / 1e6,
            "gflops": rate * flops / rows / 1e9}


def refiner_inputs(module: DRPoseModule, x: torch.Tensor, seed: int) -> tuple[torch.Tensor, ...]:
    """(y_t, y_bar, x, t) for one refiner pass: noisy poses at random timesteps around the predictor's output."""
    g = torch.Generator().manual_seed(seed)
    with torch.inference_mode():
        y_bar = module.initial(x)  # (B, 17, 3)
    t = torch.randint(0, module.diffusion.T, (len(x),), generator=g).to(x.device)
    y_t = module.diffusion.q_sample(y_bar, t, torch.randn(y_bar.shape, generator=g).to(x.device))
    return y_t, y_bar, x, t


def profile_refiner(module: DRPoseModule, inputs: Sequence[torch.Tensor], device: torch.device,
                    top: int = 12) -> list[dict[str, Any]]:
    """Top ops (by self time) of one refiner pass under ``torch.profiler``, after a warm-up pass."""
    cuda = device.type == "cuda"
    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if cuda else [])
    with torch.inference_mode():
        module.refiner(*inputs)
        synchronize(device)
        with profile(activities=activities) as prof:
            module.refiner(*inputs)
            synchronize(device)
    self_us = (lambda e: e.self_device_time_total) if cuda else (lambda e: e.self_cpu_time_total)  # noqa: E731
    events = sorted(prof.key_averages(), key=self_us, reverse=True)
    total = sum(self_us(e) for e in events) or 1.0
    return [{"op": e.key, "self_ms": self_us(e) / 1e3, "share": self_us(e) / total, "calls": e.count}
            for e in events[:top]]


class TrainingProbe(L.Callback):
    """Stamps the end of every training step (fetch, forward, backward, optimizer) and counts step 0's FLOPs."""

    def __init__(self, device: torch.device) -> None:
        self.device = device
        self.stamps: list[float] = []
        self.sizes: list[int] = []
        self.counter: FlopCounterMode | None = None
        self.step_flops: tuple[int, int] | None = None  # (FLOPs, rows) of the first step

    def on_train_batch_start(self, trainer: L.Trainer, pl_module: L.LightningModule, batch: Any,
                             batch_idx: int) -> None:
        if self.step_flops is None and self.counter is None:
            self.counter = flop_counter()
            self.counter.__enter__()

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs: Any, batch: Any,
                           batch_idx: int) -> None:
        if self.counter is not None:
            self.counter.__exit__(None, None, None)
            self.step_flops = (self.counter.get_total_flops(), len(batch["pose_3d"]))
            self.counter = None
        synchronize(self.device)
        self.stamps.append(time.perf_counter())
        self.sizes.append(len(batch["pose_3d"]))


def bench_training(module: DRPoseModule, dm: L.LightningDataModule, args: argparse.Namespace,
                   device: torch.device) -> dict[str, Any]:
    """Refiner-stage training with the real Lightning loop (``DRPoseModule.training_step`` on cached predictor
    outputs, batches from ``PoseDataset.__getitems__``); samples/s = median over steps 2.. of batch / step time."""
    tcfg = OmegaConf.to_container(load_yaml(Path(args.conf_dir), "trainer", "cpu"))
    tcfg.pop("_target_")
    probe = TrainingProbe(device)
    trainer = L.Trainer(**{**tcfg, "accelerator": "gpu" if device.type == "cuda" else "cpu", "devices": 1,
                           "max_epochs": args.train_epochs, "logger": False, "enable_checkpointing": False,
                           "enable_progress_bar": False, "limit_val_batches": 0, "callbacks": [probe]})
    trainer.fit(module, datamodule=dm)
    module.to(device).eval()  # Lightning's teardown moves the model to the CPU
    if len(probe.stamps) < 2:
        raise ValueError(f"bench: training needs at least 2 steps to time one, got {len(probe.stamps)} "
                         f"({len(dm.dataset('train'))} rows at batch {dm.batch_size})")
    rates = [probe.sizes[i] / (probe.stamps[i] - probe.stamps[i - 1]) for i in range(1, len(probe.stamps))]
    flops, rows = probe.step_flops
    rate = statistics.median(rates)
    return {"batch": dm.batch_size, "samples_per_s": rate, "steps_timed": len(rates), "epochs": args.train_epochs,
            "mflop_per_sample": flops / rows / 1e6, "gflops": rate * flops / rows / 1e9}


def split_mpjpe(module: DRPoseModule, dm: L.LightningDataModule, H: int, K: int, precision: str,
               chunk_rows: int, device: torch.device) -> tuple[float, torch.Tensor]:
    """MPJPE (mm) of the averaged hypotheses over the synthetic test split, and the hypotheses."""
    ds = dm.dataset("test")
    x, y0, ids = (ds.tensors[k].to(device) for k in ("pose_2d", "pose_3d", "index"))
    hyps = sampling_fn(module, x, ids, H, K, precision, chunk_rows)()  # (N, H, 17, 3)
    return float(mpjpe(average(hyps), y0).mean()) * 1000.0, hyps


def bench_bf16(module: DRPoseModule, dm: L.LightningDataModule, x: torch.Tensor, H: int, K: int, fp32_rate: float,
               weights: str, sample: dict[str, Any]) -> dict[str, Any]:
    """``sampler.precision=bf16`` (refiner under autocast): its speed and its MPJPE change on the test split."""
    row = bench_sampling(module, x, H, K, precision="bf16", **sample)
    err32, hyp32 = split_mpjpe(module, dm, H, K, "fp32", sample["chunk_rows"], sample["device"])
    err16, hyp16 = split_mpjpe(module, dm, H, K, "bf16", sample["chunk_rows"], sample["device"])
    return {"H": H, "K": K, "batch": len(x), "poses_per_s": row["poses_per_s"], "poses_per_s_fp32": fp32_rate,
            "speedup": row["poses_per_s"] / fp32_rate, "mflop_per_pose": row["mflop_per_pose"], "gflops": row["gflops"],
            "mpjpe_fp32": err32, "mpjpe_bf16": err16, "delta_mm": err16 - err32,
            "mean_joint_shift_mm": float((hyp16 - hyp32).norm(dim=-1).mean()) * 1000.0, "test_poses": len(hyp32),
            "weights": weights}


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


def add_comparisons(result: dict[str, Any]) -> None:
    """Fractions of the matmul rates, ratios to the public code (SPEC 10), batched vs naive, targets."""
    fp32, bf16 = result["machine"]["fp32_matmul_gflops"], result["machine"]["bf16_matmul_gflops"]
    rows = result["sampling"] + result["scaling"] + [result["refiner"], result["predictor"], result["training"]]
    for row in rows:
        row["fraction_of_fp32_matmul"] = row["gflops"] / fp32
    if result["bf16"] and bf16:
        result["bf16"]["fraction_of_bf16_matmul"] = result["bf16"]["gflops"] / bf16
    ours = {f"sampling_H{r['H']}_K{r['K']}": r for r in result["sampling"] if r["precision"] == "fp32"}
    ours.update(training=result["training"], refiner_pass=result["refiner"], predictor=result["predictor"])
    rate = lambda row: row.get("poses_per_s", row.get("samples_per_s"))  # noqa: E731
    result["ratios_vs_public_code"] = {k: rate(ours[k]) / v for k, (v, batch) in PUBLIC_CODE.items()
                                       if k in ours and ours[k]["batch"] == batch}
    # Dense FLOPs: what the sampling rows would cost with the conditioning computed for every hypothesis
    # (2 predictor passes + 2 H K refiner passes per pose, SPEC 6), the work the public code does per pose.
    per_pass = {"predictor": result["predictor"]["mflop_per_pose"], "refiner": result["refiner"]["mflop_per_pose"]}
    for row in result["sampling"] + result["scaling"]:
        row["dense_mflop_per_pose"] = 2 * per_pass["predictor"] + 2 * row["H"] * row["K"] * per_pass["refiner"]
        row["dense_fraction_of_fp32_matmul"] = row["poses_per_s"] * row["dense_mflop_per_pose"] / 1e3 / fp32
    naive = result["naive"]
    result["speedup_vs_naive"] = naive["batched_poses_per_s"] / naive["poses_per_s"]
    achieved = {"sampling_H10_K10": rate(ours["sampling_H10_K10"]), "training": rate(ours["training"]),
                "refiner_fraction_of_fp32_matmul": result["refiner"]["fraction_of_fp32_matmul"],
                "sampling_H10_K10_dense_fraction_of_fp32_matmul":
                    ours["sampling_H10_K10"]["dense_fraction_of_fp32_matmul"]}
    result["targets"] = {k: {"target": v, "achieved": achieved[k], "met": achieved[k] >= v} for k, v in TARGETS.items()}


def run(args: argparse.Namespace) -> dict[str, Any]:
    """All measurements; returns the bench.json content."""
    sizes = replace(QUICK if args.quick else FULL,
                    **{k: getattr(args, k) for k in ("batch", "min_time") if getattr(args, k) is not None})
    device = torch.device(args.device)
    torch.set_num_threads(args.threads)
    memory = PeakMemory(device)
    load_before = os.getloadavg()
    mm = [matmul_gflops(dt, device, sizes.matmul_n, sizes.min_time) for dt in (torch.float32, torch.bfloat16)]
    module = build_module(args, device)
    args.chunk_rows = args.chunk_rows or int(module.test_sampler["chunk_rows"])
    dm = build_data(args, sizes)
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
    result["training"] = bench_training(trained, dm, args, device)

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


def format_report(r: dict[str, Any]) -> str:
    """The human-readable table of a bench.json result."""
    m = r["machine"]
    bf = "n/a" if m["bf16_matmul_gflops"] is None else f"{m['bf16_matmul_gflops']:.0f}"
    lines = [f"drpose bench: {m['device']} ({m['device_name']}), {m['threads']} threads, torch {m['torch']}, "
             f"load average {m['load_average_before'][0]:.1f} -> {m['load_average_after'][0]:.1f}",
             f"matmul {m['matmul_n']}^3: fp32 {m['fp32_matmul_gflops']:.0f} GFLOP/s, bf16 {bf} GFLOP/s"]
    if max(m["load_average_before"][0], m["load_average_after"][0]) > m["cpu_count"]:
        lines.append(f"note: load average above {m['cpu_count']} cores: the machine was shared, rates are below "
                     "what an idle machine gives (compare the fractions of the matmul rate)")
    lines += ["", f"{'measurement':<38}{'rate /s':>11}{'MFLOP/pose':>12}{'GFLOP/s':>9}{'of fp32 mm':>11}"
                  f"{'public':>9}{'ratio':>7}"]
    ratios = r["ratios_vs_public_code"]

    def line(label: str, row: dict[str, Any], rate: float, key: str) -> str:
        pub = f"{PUBLIC_CODE[key][0]:>9.1f}{ratios[key]:>6.2f}x" if key in ratios else f"{'':>16}"
        mflop = row.get("mflop_per_pose", row.get("mflop_per_sample"))
        frac = row["fraction_of_fp32_matmul"]
        return f"{label:<38}{rate:>11.4g}{mflop:>12.1f}{row['gflops']:>9.1f}{frac:>10.1%}{pub}"

    for s in r["sampling"]:
        lines.append(line(f"sampling H={s['H']} K={s['K']} B={s['batch']} flip {s['precision']}", s, s["poses_per_s"],
                          f"sampling_H{s['H']}_K{s['K']}"))
    t, p, f = r["training"], r["predictor"], r["refiner"]
    lines += [line(f"training B={t['batch']} (samples/s)", t, t["samples_per_s"], "training"),
              line(f"refiner pass {f['name']} B={f['batch']}", f, f["poses_per_s"], "refiner_pass"),
              line(f"predictor {p['name']} B={p['batch']}", p, p["poses_per_s"], "predictor")]
    n = r["naive"]
    lines.append(f"naive refine_naive H={n['H']} K={n['K']}: {n['poses_per_s']:.1f} poses/s against batched "
                 f"{n['batched_poses_per_s']:.1f} in alternation: batched / naive = {r['speedup_vs_naive']:.2f}x")
    lines.append("dense-equivalent (conditioning per hypothesis) fraction of fp32 matmul: " + ", ".join(
        f"H={s['H']} K={s['K']} {s['dense_fraction_of_fp32_matmul']:.1%}" for s in r["sampling"]))
    lines += ["", f"scaling (batch {r['scaling'][0]['batch']}): {'H':>4}{'K':>4}{'poses/s':>10}{'poses*H*K/s':>13}"
                  f"{'peak MB':>9}"]
    for s in r["scaling"]:
        peak = "n/a" if s["peak_memory_mb"] is None else f"{s['peak_memory_mb']:.0f}"
        lines.append(f"{'':<20}{s['H']:>4}{s['K']:>4}{s['poses_per_s']:>10.1f}{s['poses_x_HK_per_s']:>13.0f}{peak:>9}")
    if r["bf16"]:
        b = r["bf16"]
        lines += ["", f"bf16 sampling H={b['H']} K={b['K']}: {b['poses_per_s']:.1f} poses/s ({b['speedup']:.2f}x "
                  f"fp32); test MPJPE fp32 {b['mpjpe_fp32']:.3f} mm, bf16 {b['mpjpe_bf16']:.3f} mm, "
                  f"delta {b['delta_mm']:+.3f} mm"]
    lines += ["", f"peak memory {r['peak_memory_mb']:.0f} MB", "targets: " + ", ".join(
        f"{k} {v['achieved']:.3g} vs {v['target']:.3g} ({'met' if v['met'] else 'NOT met'})"
        for k, v in r["targets"].items()), "", "top ops of one refiner pass:"]
    lines += [f"  {e['op']:<52}{e['self_ms']:>9.1f} ms{e['share']:>7.1%}{e['calls']:>6}" for e in r["refiner_profile"]]
    return "\n".join(lines)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    hk = lambda text: parse_grid(text)[0]  # noqa: E731
    p = argparse.ArgumentParser(prog="python -m drpose.bench", description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    p.add_argument("--threads", type=int, default=cores, help=f"torch threads (default: all cores, {cores})")
    p.add_argument("--out", type=Path, default=Path("bench.json"), help="result file (default bench.json)")
    p.add_argument("--quick", action="store_true", help="tiny batches, one short repeat (for tests)")
    p.add_argument("--grid", type=parse_grid, default=[], help="extra HxK rows after 1x1,10x1,1x10,10x10, e.g. 200x100")
    p.add_argument("--batch", type=int, default=None, help="sampling batch (default 512; 4 with --quick)")
    p.add_argument("--min-time", dest="min_time", type=float, default=None,
                   help="seconds of repeats per measurement after the warm-up (default 3; 0 with --quick)")
    p.add_argument("--precision", choices=("fp32", "bf16"), default="fp32", help="sampler.precision of the grid rows")
    p.add_argument("--chunk-rows", dest="chunk_rows", type=int, default=None,
                   help="sampler.chunk_rows (default: the sampler config)")
    p.add_argument("--naive", type=hk, default=(10, 1), help="HxK of the refine_naive comparison (default 10x1)")
    p.add_argument("--bf16-hk", dest="bf16_hk", type=hk, default=(1, 10), help="HxK of the bf16 check (default 1x10)")
    p.add_argument("--no-bf16", dest="no_bf16", action="store_true", help="skip the bf16 speed and MPJPE check")
    p.add_argument("--train-epochs", dest="train_epochs", type=int, default=1,
                   help="epochs of the training measurement")
    p.add_argument("--ckpt", type=Path, default=None, help="trained refiner checkpoint (default: random weights)")
    p.add_argument("--predictor", default="dcgct", help="conf/predictor/<name>.yaml without --ckpt")
    p.add_argument("--refiner", default="sgct_prm", help="conf/refiner/<name>.yaml without --ckpt")
    p.add_argument("--conf-dir", dest="conf_dir", type=Path, default=conf_dir(), help="the repository's conf/ folder")
    p.add_argument("--cache-dir", dest="cache_dir", type=Path, default=None,
                   help="synthetic data cache (default paths.cache_dir)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    checks = [(args.threads >= 1, f"--threads must be >= 1, got {args.threads}"),
              (args.batch is None or args.batch >= 1, f"--batch must be >= 1, got {args.batch}"),
              (args.train_epochs >= 1, f"--train-epochs must be >= 1, got {args.train_epochs}"),
              (args.ckpt is None or args.ckpt.is_file(), f"--ckpt {args.ckpt}: no such file"),
              (args.device in ("cpu", "cuda"), f"--device must be cpu or cuda, got {args.device!r}"),
              (args.device != "cuda" or torch.cuda.is_available(), "--device cuda: torch sees no CUDA device "
               f"(torch {torch.__version__}, CUDA build {torch.version.cuda})")]
    for ok, message in checks:
        if not ok:
            p.error(message)
    return args


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    for name in ("lightning.pytorch", "lightning.fabric"):
        logging.getLogger(name).setLevel(logging.WARNING)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=PossibleUserWarning)
        result = run(args)
    atomic_write_json(args.out, result)
    print(format_report(result))
    print(f"\nwrote {args.out}")
    return result


if __name__ == "__main__":
    main()
