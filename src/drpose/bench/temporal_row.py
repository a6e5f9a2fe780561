"""The benchmark's ``temporal`` row: predict.py's lifting of a frame sequence with a temporal checkpoint, in
frames/s: the TCN predictor (conf/predictor/tcn.yaml: receptive field 27, centred, random weights) on each
frame's window with flip TTA, the root fit, and the run's refiner conditioned on the same window
(``refiner.window``, random weights, as experiment=cmu_temporal) at H=1 (the sampler's K) with the JPMA
reduction, through predict.py's own loop (:func:`drpose.cli.predict.lift`, ``batch_size`` frames a pass).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from drpose.bench.timing import median_rate
from drpose.cli.predict import lift
from drpose.cli.predict_windows import model_frames
from drpose.lit.build import predictor_from_cfg, refiner_from_cfg
from drpose.lit.common import window_of
from drpose.lit.drpose_module import DRPoseModule
from drpose.settings import SamplerSettings

BATCH = 256  # conf/predict.yaml's batch_size


def temporal_module(module: DRPoseModule, predictor_cfg: DictConfig, seed: int) -> DRPoseModule:
    """The run's module (its schedule and sampler) with the predictor of ``predictor_cfg``
    (conf/predictor/tcn.yaml) and the run's refiner config conditioned on the predictor's receptive field of
    frames, both in random weights seeded by ``seed``, in eval mode."""
    torch.manual_seed(seed)
    stored = OmegaConf.to_container(predictor_cfg, resolve=True)
    predictor = predictor_from_cfg(stored)
    refiner_cfg = {**module.cfg["refiner"], "window": int(predictor.receptive_field), "causal": bool(predictor.causal)}
    device = next(module.refiner.parameters()).device
    return DRPoseModule(predictor.to(device), refiner_from_cfg(refiner_cfg).to(device), module.diffusion,
                        module.loss_fn, None, module.sampler, module.condition,
                        config={**module.cfg, "predictor": stored, "refiner": refiner_cfg}).eval()


def bench_temporal(module: DRPoseModule, x: torch.Tensor, camera: torch.Tensor, chunk_rows: int,
                   device: torch.device, min_time: float) -> dict[str, Any]:
    """Frames/s of predict.py's lifting of the sequence ``x`` (N, 17, 2) with cameras (N, 9), one run of
    frames: the whole, and apart the lifter (predictor on the windows, root) and the refiner (H=1, JPMA)."""
    sampler = SamplerSettings(H=1, K=int(module.sampler["K"]), chunk_rows=chunk_rows)
    cfg = OmegaConf.create({"batch_size": BATCH, "progress": False, "reduction": "aggregate"})
    one_run = np.zeros(len(x), dtype=bool)
    frames = model_frames(module.predictor, x, one_run, causal=False)  # (N, RF, 17, 2)
    windows = model_frames(module.refiner, x, one_run, causal=False) if window_of(module.refiner) > 1 else None
    weights = torch.ones(x.shape[:2], device=x.device)  # (N, 17)
    parts: list[dict[str, float]] = []

    def run() -> None:
        seconds = {"lifter": 0.0, "refiner": 0.0}
        with torch.inference_mode():
            lift(module, frames, x, camera, weights, sampler, cfg, seconds, windows)
        parts.append(seconds)

    rate = median_rate(run, len(x), device, min_time)
    part_rate = lambda k: float(np.median([len(x) / p[k] for p in parts[1:]]))  # noqa: E731  (after the warm-up)
    return {"predictor": module.cfg["predictor"]["name"], "refiner": module.cfg["refiner"]["name"],
            "refiner_window": window_of(module.refiner),
            "receptive_field": int(module.predictor.receptive_field), "causal": bool(module.predictor.causal),
            "H": sampler.H, "K": sampler.K, "frames": len(x), "batch": BATCH, "frames_per_s": rate,
            "lifter_frames_per_s": part_rate("lifter"), "refiner_frames_per_s": part_rate("refiner"),
            "threads": torch.get_num_threads(), "measured": "predict.py's lift loop, median over repeats"}
