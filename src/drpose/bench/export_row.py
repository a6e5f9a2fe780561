"""The benchmark's ``export`` row: the onnxruntime sampler against eager sampling, in the same run.

Both paths start from the same 2D batch (predictor with flip TTA, then H x K DDIM steps with flip TTA) and
are timed in alternation by the benchmark's own paired timer, so load drifts hit both alike.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from drpose.export.graphs import export_onnx
from drpose.export.onnx_runner import META_FILE, OnnxSampler

# Largest coordinate difference (mm) for "matches eager": fp32 kernel rounding of two runtimes over K steps
# (1e-3 mm = 1e-6 m, ~10 float32 ulps at 1 m).
MATCH_MM = 1e-3
PairedTimer = Callable[[Sequence[Callable[[], Any]], int], list[float]]


def bench_export(module: Any, x: torch.Tensor, ids: torch.Tensor, H: int, K: int, timer: PairedTimer,
                 threads: int) -> dict[str, Any]:
    """Poses/s of the exported sampler and of eager sampling (interleaved), and their largest difference.

    ``module`` is a DRPoseModule in eval mode on the CPU; ``timer(fns, items)`` returns each fn's items/s.
    The exported graphs condition on the flip-averaged pose: other ``refiner.condition`` choices get a row
    that says so instead of a figure.
    """
    if module.condition != "flip_mean":
        return {"skipped": f"refiner.condition={module.condition}: the exported graphs support flip_mean only"}
    import onnxruntime

    seed, eta = int(module.sampler["seed"]), float(module.sampler["eta"])
    with tempfile.TemporaryDirectory(prefix="drpose_export_") as folder:
        t0 = time.perf_counter()
        export_onnx(module.predictor.eval(), module.refiner.eval(), folder)
        export_s = time.perf_counter() - t0
        (Path(folder) / META_FILE).write_text(json.dumps({"diffusion": dict(module.cfg["diffusion"])}))
        runner = OnnxSampler(folder, threads=threads)
    x_np, ids_np = x.cpu().numpy(), ids.cpu().numpy()

    def eager() -> torch.Tensor:
        with torch.inference_mode():
            initial = module.initial(x)
            return module.hypotheses({"pose_2d": x, "index": ids}, initial, H=H, K=K, flip=True, seed=seed, eta=eta,
                                     precision="fp32")[0]

    def exported() -> np.ndarray:
        return runner.hypotheses(x_np, runner.initial(x_np), ids_np, H=H, K=K, eta=eta, seed=seed)

    diff_mm = float(np.abs(exported() - eager().numpy()).max()) * 1e3
    eager_rate, export_rate = timer([eager, exported], len(x))
    return {"H": H, "K": K, "batch": len(x), "flip": True, "runtime": f"onnxruntime {onnxruntime.__version__}",
            "threads": threads, "poses_per_s": export_rate, "eager_poses_per_s": eager_rate,
            "speedup_vs_eager": export_rate / eager_rate, "max_abs_diff_mm": diff_mm,
            "matches_eager": diff_mm < MATCH_MM, "match_tolerance_mm": MATCH_MM, "export_seconds": export_s,
            "measured": "in alternation with eager sampling"}
