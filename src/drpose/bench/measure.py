"""The individual measurements: end-to-end sampling, one network pass, refiner training, the bf16 check."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import lightning as L
import torch
from torch.profiler import ProfilerActivity, profile
from torch.utils.flop_counter import FlopCounterMode

from drpose.bench.flops import count_flops, flop_counter
from drpose.bench.memory import PeakMemory
from drpose.bench.timing import median_rate, synchronize
from drpose.diffusion.reduction import average
from drpose.diffusion.refine import refine_naive
from drpose.lit.drpose_module import DRPoseModule
from drpose.metrics.functional import mpjpe


def sampling_fn(module: DRPoseModule, x: torch.Tensor, ids: torch.Tensor, H: int, K: int, precision: str,
                chunk_rows: int, naive: bool = False, compile: bool = False) -> Callable[[], torch.Tensor]:
    """End to end from 2D: the predictor with flip TTA, then H x K refinement with flip TTA (docs/method.md#cost),
    through ``DRPoseModule.conditioning`` and ``hypotheses`` as eval.py (either ``refiner.condition``)."""
    def run() -> torch.Tensor:
        with torch.inference_mode():
            _, y_bar, y_bar_flipped, _ = module.conditioning(x)  # (B, 17, 3) each
            if naive:
                s = module.sampler
                return refine_naive(module.refiner, x, y_bar, module.diffusion, H=H, K=K, eta=s["eta"], flip=True,
                                    seed=s["seed"], sample_ids=ids, y_bar_flipped=y_bar_flipped)
            batch = {"pose_2d": x, "index": ids}
            return module.hypotheses(batch, y_bar, y_bar_flipped, H=H, K=K, flip=True, precision=precision,
                                     chunk_rows=chunk_rows, compile=compile)[0]  # (B, H, 17, 3)
    return run


def bench_sampling(module: DRPoseModule, x: torch.Tensor, H: int, K: int, *, precision: str, chunk_rows: int,
                   device: torch.device, min_time: float, memory: PeakMemory, flops_seen: dict[tuple, int],
                   naive: bool = False, compile: bool = False) -> dict[str, Any]:
    """Poses/s of one (H, K) at batch len(x) (warm-up: the same rows with K=1), FLOPs counted on one pose
    (rows are independent, so FLOPs are linear in the batch; ``flops_seen`` keeps the counts of this run).
    A compiled row does the eager row's work (its FLOPs are counted eagerly: the counter cannot see inside
    a compiled graph); its warm-up call includes the compile."""
    ids = torch.arange(len(x), device=device)
    make = lambda n, k, c=compile: sampling_fn(module, x[:n], ids[:n], H, k, precision, chunk_rows, naive, c)  # noqa: E731
    key = (H, K, precision, naive)
    if key not in flops_seen:
        flops_seen[key] = count_flops(make(1, K, False))
    flops = flops_seen[key]
    resettable = memory.reset()
    t0 = time.perf_counter()
    make(len(x), 1)()  # warm-up (and, compiled, the compile of this shape)
    warmup_s = time.perf_counter() - t0
    rate = median_rate(make(len(x), K), len(x), device, min_time, warmup=lambda: None)
    return {"H": H, "K": K, "batch": len(x), "flip": True, "precision": precision, "compile": compile,
            "poses_per_s": rate, "mflop_per_pose": flops / 1e6, "gflops": rate * flops / 1e9,
            "warmup_s": warmup_s, "peak_memory_mb": memory.current() if resettable else None}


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


def bench_training(module: DRPoseModule, dm: L.LightningDataModule, trainer_settings: dict[str, Any], epochs: int,
                   device: torch.device) -> dict[str, Any]:
    """Refiner-stage training with the real Lightning loop (``DRPoseModule.training_step`` on cached predictor
    outputs, batches from ``PoseDataset.__getitems__``); samples/s = median over steps 2.. of batch / step time."""
    probe = TrainingProbe(device)
    trainer = L.Trainer(**{**trainer_settings, "accelerator": "gpu" if device.type == "cuda" else "cpu", "devices": 1,
                           "max_epochs": epochs, "logger": False, "enable_checkpointing": False,
                           "enable_progress_bar": False, "limit_val_batches": 0, "callbacks": [probe]})
    trainer.fit(module, datamodule=dm)
    module.to(device).eval()  # Lightning's teardown moves the model to the CPU
    if len(probe.stamps) < 2:
        raise ValueError(f"bench: training needs at least 2 steps to time one, got {len(probe.stamps)} "
                         f"({len(dm.dataset('train'))} rows at batch {dm.batch_size})")
    rates = [probe.sizes[i] / (probe.stamps[i] - probe.stamps[i - 1]) for i in range(1, len(probe.stamps))]
    flops, rows = probe.step_flops
    rate = statistics.median(rates)
    return {"batch": dm.batch_size, "samples_per_s": rate, "steps_timed": len(rates), "epochs": epochs,
            "mflop_per_sample": flops / rows / 1e6, "gflops": rate * flops / rows / 1e9}


def subset_mpjpe(module: DRPoseModule, x: torch.Tensor, y0: torch.Tensor, ids: torch.Tensor, H: int, K: int,
                 precision: str, chunk_rows: int, compile: bool) -> tuple[float, torch.Tensor]:
    """MPJPE (mm) of the averaged hypotheses (P-Agg) of these test poses against their ground truth."""
    hyps = sampling_fn(module, x, ids, H, K, precision, chunk_rows, compile=compile)()  # (N, H, 17, 3)
    return float(mpjpe(average(hyps), y0).mean()) * 1000.0, hyps


def bench_bf16(module: DRPoseModule, test: dict[str, torch.Tensor], x: torch.Tensor, H: int, K: int,
               fp32_rows: dict[bool, dict[str, Any]], weights: str, poses: str, sample: dict[str, Any]) -> dict[str, Any]:
    """``sampler.precision=bf16`` (a bf16 copy of the refiner), eager and compiled: speed against the fp32 rows
    of the same run (``fp32_rows[compile]``), and the MPJPE change on the test poses ``test`` (2D, 3D, ids)
    against the fp32 reference path (eager)."""
    rows = {c: bench_sampling(module, x, H, K, precision="bf16", compile=c, **sample) for c in fp32_rows}
    best = max(rows, key=lambda c: rows[c]["poses_per_s"])
    chunk = sample["chunk_rows"]
    args = (test["pose_2d"], test["pose_3d"], test["index"], H, K)
    err32, hyp32 = subset_mpjpe(module, *args, "fp32", chunk, False)
    err16, hyp16 = subset_mpjpe(module, *args, "bf16", chunk, best)
    fp32_eager = fp32_rows[False]["poses_per_s"]
    return {"H": H, "K": K, "batch": len(x), "compile": best, "poses_per_s": rows[best]["poses_per_s"],
            "poses_per_s_fp32": fp32_eager, "speedup": rows[best]["poses_per_s"] / fp32_eager,
            "speedup_eager_vs_fp32_eager": rows[False]["poses_per_s"] / fp32_eager,
            **({"speedup_compiled_vs_fp32_compiled": rows[True]["poses_per_s"] / fp32_rows[True]["poses_per_s"]}
               if True in rows else {}),
            "rows": [rows[c] for c in rows], "mflop_per_pose": rows[best]["mflop_per_pose"],
            "gflops": rows[best]["gflops"], "mpjpe_fp32": err32, "mpjpe_bf16": err16, "delta_mm": err16 - err32,
            "mean_joint_shift_mm": float((hyp16 - hyp32).norm(dim=-1).mean()) * 1000.0, "test_poses": len(hyp32),
            "poses": poses, "weights": weights}
