"""Multi-hypothesis refinement: H hypotheses x K DDIM steps with flip test-time augmentation
(docs/method.md#hypotheses-and-flip-augmentation).

All B*H (sample, hypothesis) rows go through the refiner together, chunked over rows so that memory stays
bounded; each chunk runs all K steps. Refiners that accept ``group`` (SGCT) get one 2D pose and timestep
per sample and flip pass instead of one per row, so their conditioning is computed once for H hypotheses.
Every row's noise is the counter-based noise of (seed, sample id, hypothesis id, step) (step 0: the start
y_T; step k+1: the fresh noise of DDIM step k), and the refiner sees each row independently, so the
hypotheses do not depend on the chunk size, the batch composition or H (hypothesis i is the same for
H=10 and H=200).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import torch
from torch import nn

from drpose.diffusion.noise import row_noise
from drpose.diffusion.prepared import prepared_refiner
from drpose.diffusion.samplers import SAMPLERS, Sampler
from drpose.diffusion.schedule import GaussianDiffusion
from drpose.geometry.skeleton import NUM_JOINTS, flip_pose

Refiner = Callable[[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
PRECISIONS = ("fp32", "bf16")


class _FlipTTADenoiser:
    """``denoise(y_t, t)`` over one chunk's rows; with flip, both passes in one refiner call."""

    def __init__(
        self, refiner: Refiner, y_bar: torch.Tensor, x: torch.Tensor, group: int, flip: bool, bf16: bool
    ) -> None:
        self.refiner = refiner
        self.y_bar = y_bar  # (n, 17, 3), or (2n, 17, 3) = [plain; flipped] with flip
        self.x = x  # one 2D pose per group of rows: (n / group, 17, 2), or (2n / group, 17, 2) with flip
        self.group = () if group == 1 else (group,)  # refiners without ``accepts_group`` get per-row x
        self.flip = flip
        # Refiners that cast their inputs to their weights' dtype come as a bf16 copy (refine): no autocast.
        self.autocast = bf16 and not getattr(refiner, "casts_inputs", False)

    def __call__(self, y_t: torch.Tensor, t: int) -> torch.Tensor:
        n = y_t.shape[0]
        y_in = torch.cat([y_t, flip_pose(y_t)]) if self.flip else y_t  # (2n, 17, 3) with flip
        t_rows = torch.full((self.x.shape[0],), t, dtype=torch.int64, device=y_t.device)
        with torch.autocast(device_type=y_t.device.type, dtype=torch.bfloat16, enabled=self.autocast):
            out = self.refiner(y_in, self.y_bar, self.x, t_rows, *self.group)
        out = out.float()  # the sampler state stays fp32
        if self.flip:
            out = 0.5 * (out[:n] + flip_pose(out[n:]))  # un-flip the mirrored pass and average
        return out


def _check_inputs(
    x: torch.Tensor, y_bar: torch.Tensor, sample_ids: torch.Tensor | None, y_bar_flipped: torch.Tensor | None
) -> torch.Tensor:
    """Validate shapes; returns the (B,) int64 sample ids (default 0..B-1)."""
    if x.ndim not in (3, 4) or x.shape[-2:] != (NUM_JOINTS, 2):
        raise ValueError(f"refine: x must have shape (B, {NUM_JOINTS}, 2) or a window (B, T, {NUM_JOINTS}, 2), "
                         f"got {tuple(x.shape)}")
    B = x.shape[0]
    if y_bar.shape != (B, NUM_JOINTS, 3):
        raise ValueError(f"refine: y_bar must have shape ({B}, {NUM_JOINTS}, 3) like x, got {tuple(y_bar.shape)}")
    if y_bar_flipped is not None and y_bar_flipped.shape != y_bar.shape:
        raise ValueError(
            f"refine: y_bar_flipped must have shape {tuple(y_bar.shape)}, got {tuple(y_bar_flipped.shape)}"
        )
    if sample_ids is None:
        return torch.arange(B, dtype=torch.int64, device=x.device)
    if sample_ids.shape != (B,) or sample_ids.dtype != torch.int64:
        raise ValueError(
            f"refine: sample_ids must be a ({B},) int64 tensor, got shape {tuple(sample_ids.shape)} "
            f"dtype {sample_ids.dtype}"
        )
    return sample_ids.to(x.device)


def _get_sampler(name: str) -> Sampler:
    if name not in SAMPLERS:
        raise KeyError(f"refine: unknown sampler '{name}'; available: {sorted(SAMPLERS)}")
    return SAMPLERS[name]


def _warn_if_training(refiner: Refiner) -> None:
    if isinstance(refiner, nn.Module) and refiner.training:
        warnings.warn("refine: the refiner is in training mode (dropout active); call refiner.eval() first",
                      stacklevel=3)


def refine(
    refiner: Refiner,
    x: torch.Tensor,
    y_bar: torch.Tensor,
    diffusion: GaussianDiffusion,
    *,
    H: int,
    K: int,
    eta: float = 1.0,
    flip: bool = True,
    seed: int = 0,
    sample_ids: torch.Tensor | None = None,
    chunk_rows: int = 65536,
    return_steps: bool = False,
    precision: str = "fp32",
    method: str = "ddim",
    y_bar_flipped: torch.Tensor | None = None,
    compile: bool = False,
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """H hypotheses per sample: x (B, 17, 2), y_bar (B, 17, 3) -> (B, H, 17, 3) [, steps (B, K, H, 17, 3)].

    A refiner conditioned on a window of frames (``reads_window``) takes x as (B, T, 17, 2); the mirrored
    pass mirrors every frame of it.

    ``sample_ids`` (B,) int64 key the noise (pass dataset row indices for batch-independent results;
    default 0..B-1). ``chunk_rows`` bounds the rows of one refiner call (both flip passes included).
    ``y_bar_flipped``: the predictor's output for the flipped 2D, used by the mirrored pass;
    default ``flip_pose(y_bar)``. ``precision="bf16"``: a bf16 copy of refiners with ``casts_inputs`` (bf16 end
    to end), others under autocast; the sampler state stays fp32. ``compile``: refiners with ``compiles_slices``
    run with an inductor-compiled row slice (drpose.diffusion.prepared; same result up to fp32 rounding).
    """
    sample_ids = _check_inputs(x, y_bar, sample_ids, y_bar_flipped)
    if not isinstance(H, int) or H < 1:
        raise ValueError(f"refine: H (hypotheses) must be an int >= 1, got {H!r}")
    if precision not in PRECISIONS:
        raise ValueError(f"refine: precision must be one of {PRECISIONS}, got {precision!r}")
    passes = 2 if flip else 1
    if not isinstance(chunk_rows, int) or chunk_rows < passes:
        raise ValueError(f"refine: chunk_rows must be an int >= {passes} (flip={flip}), got {chunk_rows!r}")
    sample_fn = _get_sampler(method)
    grid = diffusion.ddim_grid(K)
    _warn_if_training(refiner)
    if not isinstance(compile, bool):
        raise ValueError(f"refine: compile must be true or false, got {compile!r}")
    refiner = prepared_refiner(refiner, precision, compile)  # bf16 / compiled copies, made once per weights

    with torch.inference_mode():
        device = x.device
        B = x.shape[0]
        N = B * H  # rows, ordered (sample, hypothesis)
        x, y_bar = x.float(), y_bar.float()
        if flip:
            y_bar_f = y_bar_flipped.float() if y_bar_flipped is not None else flip_pose(y_bar)
            x_pair = torch.cat([x, flip_pose(x)])  # (2B, [T,] 17, 2): rows b and B + b of sample b
            y_bar_pair = torch.cat([y_bar, y_bar_f])  # (2B, 17, 3)
        out = torch.empty(N, NUM_JOINTS, 3, device=device)
        steps_out = torch.empty(B, K, H, NUM_JOINTS, 3, device=device) if return_steps else None
        rows_per_chunk = chunk_rows // passes
        # Refiners with ``accepts_group`` (SGCTRefiner) condition once per sample and pass, not once per
        # hypothesis: chunks then hold whole samples (rows are independent, so the result is the same).
        group = H if H > 1 and rows_per_chunk >= H and getattr(refiner, "accepts_group", False) else 1
        rows_per_chunk -= rows_per_chunk % group
        n_chunks = -(-N // rows_per_chunk)
        for ci in range(n_chunks):
            r0, r1 = ci * rows_per_chunk, min(N, (ci + 1) * rows_per_chunk)
            rows = torch.arange(r0, r1, dtype=torch.int64, device=device)  # (n,)
            b, h = rows // H, rows % H
            # Conditioning rows, gathered once per chunk and reused by all K steps.
            cond = torch.cat([b, b + B]) if flip else b  # (2n,) | (n,) rows of the [plain; flipped] inputs
            x_src, y_bar_src = (x_pair, y_bar_pair) if flip else (x, y_bar)
            denoise = _FlipTTADenoiser(
                refiner, y_bar_src[cond], x_src[cond[::group]], group, flip, precision == "bf16"
            )
            sid = sample_ids[b]
            y_T = row_noise(seed, sid, h, 0)  # (n, 17, 3) pure Gaussian start (step 0)

            def fresh_noise(i: int, sid: torch.Tensor = sid, h: torch.Tensor = h) -> torch.Tensor:
                return row_noise(seed, sid, h, i + 1)  # DDIM step i uses counter step i + 1

            res = sample_fn(
                denoise, y_T, grid, diffusion.alpha_bar, eta=eta, noise=fresh_noise, clamp=diffusion.clamp,
                return_steps=return_steps,
            )
            if return_steps:
                final, steps = res  # (n, 17, 3), (K, n, 17, 3)
                out[r0:r1] = final
                steps_out[b, :, h] = steps.transpose(0, 1)  # (n, K, 17, 3) into (B, K, H, 17, 3)
            else:
                out[r0:r1] = res
        hyps = out.view(B, H, NUM_JOINTS, 3)
        return (hyps, steps_out) if return_steps else hyps


def refine_naive(
    refiner: Refiner,
    x: torch.Tensor,
    y_bar: torch.Tensor,
    diffusion: GaussianDiffusion,
    *,
    H: int,
    K: int,
    eta: float = 1.0,
    flip: bool = True,
    seed: int = 0,
    sample_ids: torch.Tensor | None = None,
    method: str = "ddim",
    y_bar_flipped: torch.Tensor | None = None,
) -> torch.Tensor:
    """Reference for :func:`refine`: a Python loop over hypotheses, separate plain and flipped passes.

    The same computation and noise as :func:`refine` (the benchmark baseline), (B, H, 17, 3).
    """
    sample_ids = _check_inputs(x, y_bar, sample_ids, y_bar_flipped)
    if not isinstance(H, int) or H < 1:
        raise ValueError(f"refine_naive: H (hypotheses) must be an int >= 1, got {H!r}")
    sample_fn = _get_sampler(method)
    grid = diffusion.ddim_grid(K)
    _warn_if_training(refiner)
    with torch.inference_mode():
        x, y_bar = x.float(), y_bar.float()
        y_bar_f = y_bar_flipped.float() if y_bar_flipped is not None else flip_pose(y_bar)
        x_f = flip_pose(x)
        B = x.shape[0]

        def denoise(y_t: torch.Tensor, t: int) -> torch.Tensor:
            t_rows = torch.full((B,), t, dtype=torch.int64, device=x.device)
            out = refiner(y_t, y_bar, x, t_rows)
            if flip:
                out = 0.5 * (out + flip_pose(refiner(flip_pose(y_t), y_bar_f, x_f, t_rows)))
            return out

        hyps = []
        for i in range(H):
            hyp = torch.full((B,), i, dtype=torch.int64, device=x.device)
            y_T = row_noise(seed, sample_ids, hyp, 0)
            hyps.append(sample_fn(denoise, y_T, grid, diffusion.alpha_bar, eta=eta, clamp=diffusion.clamp,
                                  noise=lambda k, hyp=hyp: row_noise(seed, sample_ids, hyp, k + 1)))
        return torch.stack(hyps, dim=1)  # (B, H, 17, 3)
