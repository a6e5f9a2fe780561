"""Run an exported sampler with onnxruntime: the predictor graph, then H hypotheses x K DDIM steps
(docs/method.md#ddim-sampling).

The noise is drpose's counter-based noise of (seed, sample id, hypothesis id, step) and the step grid and
coefficients come from the same functions as eager ``refine``, so for the same seed the hypotheses equal
``eval.py``'s up to floating-point rounding of the two runtimes' kernels.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from drpose.diffusion.noise import row_noise
from drpose.diffusion.samplers import ddim_steps
from drpose.diffusion.schedule import create_diffusion
from drpose.export.graphs import PREDICTOR_INPUTS
from drpose.geometry.skeleton import NUM_JOINTS, flip_pose

META_FILE = "sampler.json"


def _onnxruntime():
    try:
        import onnxruntime
    except ImportError as err:
        raise ImportError("the exported sampler needs onnxruntime: pip install -e '.[export]'") from err
    return onnxruntime


class OnnxSampler:
    """The exported predictor and DDIM step of one checkpoint (a folder written by ``drpose-export``)."""

    def __init__(self, folder: str | Path, threads: int | None = None) -> None:
        ort = _onnxruntime()
        folder = Path(folder)
        meta_path = folder / META_FILE
        if not meta_path.is_file():
            raise FileNotFoundError(f"{folder}: no {META_FILE}; not a folder written by drpose-export")
        self.meta: dict[str, Any] = json.loads(meta_path.read_text())
        self.diffusion = create_diffusion(**self.meta["diffusion"])
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads or torch.get_num_threads()
        options.inter_op_num_threads = 1
        self.sessions = {name: ort.InferenceSession(str(folder / f"{name}.onnx"), options,
                                                    providers=["CPUExecutionProvider"])
                         for name in ("predictor", "ddim_step")}

    def initial(self, x: np.ndarray, rows_per_call: int = 256) -> np.ndarray:
        """The predictor with flip TTA: x (B, 17, 2) -> (B, 17, 3), in calls of ``rows_per_call`` poses."""
        x = np.ascontiguousarray(x, dtype=np.float32)
        run = self.sessions["predictor"].run
        parts = [run(None, {PREDICTOR_INPUTS[0]: x[i:i + rows_per_call]})[0] for i in range(0, len(x), rows_per_call)]
        return np.concatenate(parts) if parts else np.zeros((0, NUM_JOINTS, 3), np.float32)

    def hypotheses(self, x: np.ndarray, initial: np.ndarray, sample_ids: np.ndarray, *, H: int, K: int,
                   eta: float = 1.0, seed: int = 0, flip: bool = True, rows_per_call: int = 512) -> np.ndarray:
        """(B, H, 17, 3) root-relative hypotheses as ``DRPoseModule.hypotheses`` (flip TTA in every step).

        ``rows_per_call`` bounds the refiner rows of one step call (both flip passes counted).
        """
        if not flip:
            raise ValueError("OnnxSampler: the exported DDIM step has flip TTA built in; sampler.flip=false "
                             "is not available in the exported path")
        if not isinstance(H, int) or H < 1:
            raise ValueError(f"OnnxSampler: H must be an int >= 1, got {H!r}")
        x = np.ascontiguousarray(x, dtype=np.float32)
        y_bar = np.ascontiguousarray(initial, dtype=np.float32)
        ids = torch.as_tensor(np.asarray(sample_ids, dtype=np.int64))
        steps = ddim_steps(self.diffusion.ddim_grid(K), self.diffusion.alpha_bar, eta)
        clamp = self.diffusion.clamp
        if clamp is None:
            raise ValueError("OnnxSampler: the exported step clamps; a diffusion with clamp=None is not supported")
        coefs = [np.array([s.sqrt_ab, s.sqrt_one_minus_ab, s.sqrt_ab_next, s.c, s.sigma, clamp], dtype=np.float32)
                 for s in steps]
        run = self.sessions["ddim_step"].run
        per_call = max(1, rows_per_call // (2 * H))  # samples per call
        out = np.empty((len(x), H, NUM_JOINTS, 3), dtype=np.float32)
        for s0 in range(0, len(x), per_call):
            s1 = min(len(x), s0 + per_call)
            u = s1 - s0
            sid = ids[s0:s1].repeat_interleave(H)  # (u*H,) rows ordered (sample, hypothesis)
            hid = torch.arange(H, dtype=torch.int64).repeat(u)
            feeds = {"y_bar": np.stack([y_bar[s0:s1], flip_pose(y_bar[s0:s1])]),
                     "x": np.stack([x[s0:s1], flip_pose(x[s0:s1])])}
            y = row_noise(seed, sid, hid, 0).numpy().reshape(u, H, NUM_JOINTS, 3)
            for i, (st, coef) in enumerate(zip(steps, coefs)):
                z = (row_noise(seed, sid, hid, i + 1).numpy().reshape(u, H, NUM_JOINTS, 3) if st.sigma > 0.0
                     else np.zeros_like(y))
                y_next, y0_hat = run(None, {**feeds, "y": y, "t": np.array(st.t, dtype=np.int64), "coef": coef,
                                            "z": z})
                y = y0_hat if st.t_next < 0 else y_next  # the last step returns y0_hat (samplers.sample_ddim)
            out[s0:s1] = y
        out[..., 0, :] = 0.0  # joint 0 set to zero, the other joints kept (DRPoseModule.hypotheses' root rule)
        return out
