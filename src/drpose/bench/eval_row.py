"""The benchmark's ``eval`` row: the real Lightning test loop of ``eval.py`` at the sampling rows' H and K.

``trainer.test`` on the benchmark's DataModule (test split): per batch the predictor with flip TTA, ``refine``
with H x K and flip TTA, every reduction (P-Agg, J-Agg, the two oracles) and every metric update
(:class:`drpose.evaluation.callback.PoseEvaluation`), as ``drpose.evaluation.test_run.run_test`` runs them; no figures, no
results files, no start-up. Its poses/s next to the sampling row's tells what the test loop costs beyond the
sampler.
"""

from __future__ import annotations

import time
from typing import Any

import lightning as L
import torch

from drpose.evaluation.callback import PoseEvaluation


def bench_eval(module: Any, dm: L.LightningDataModule, H: int, K: int, device: torch.device) -> dict[str, Any]:
    """Poses/s of one ``trainer.test`` pass over ``dm``'s test split with ``sampler.H=H``, ``sampler.K=K``."""
    sampler = {**module.sampler, "H": H, "K": K, "flip": True, "precision": "fp32", "return_steps": False}
    trainer = L.Trainer(accelerator="gpu" if device.type == "cuda" else "cpu", devices=1, logger=False,
                        enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                        callbacks=[PoseEvaluation(dm, "test")])
    poses = dm.evaluation_dataset("test").n
    try:
        t0 = time.perf_counter()
        trainer.test(module.with_sampler(sampler), dataloaders=dm.evaluation_loader("test"), verbose=False)
        seconds = time.perf_counter() - t0
    finally:
        module.to(device).eval()
    return {"H": H, "K": K, "poses": poses, "batch": dm.eval_batch_size, "seconds": seconds,
            "poses_per_s": poses / seconds, "threads": torch.get_num_threads(),
            "includes": "Lightning test loop: predictor, refine, every reduction and metric update"}
