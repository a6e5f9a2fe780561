"""Samplers as plain functions with one shared signature (k-diffusion style).

``sampler(denoise, y_T, grid, alpha_bar, *, eta, noise, clamp, callback, return_steps)`` where
``denoise(y_t, t: int) -> y0_hat`` (x0-prediction, same shape as y_t), ``grid`` the (t, t_next) pairs,
``noise(step) -> tensor like y_t`` the fresh noise of step ``step`` (0-based; None: ``randn_like``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import torch

Denoiser = Callable[[torch.Tensor, int], torch.Tensor]
NoiseFn = Callable[[int], torch.Tensor]
StepCallback = Callable[[dict[str, Any]], None]


@dataclass(frozen=True)
class DDIMStep:
    """Host-side float64 coefficients of one DDIM step ``t -> t_next`` (docs/method.md#ddim-sampling)."""

    t: int
    t_next: int
    sqrt_ab: float  # sqrt(ab_t)
    sqrt_one_minus_ab: float  # sqrt(1 - ab_t)
    sqrt_ab_next: float  # sqrt(ab_next)
    c: float  # sqrt(1 - ab_next - sigma^2)
    sigma: float


def ddim_steps(grid: Sequence[tuple[int, int]], alpha_bar: torch.Tensor, eta: float) -> list[DDIMStep]:
    """Precompute every step's coefficients in float64 (DDIM, Song et al. 2021, eq. 12 and 16)."""
    if not 0.0 <= eta <= 1.0:
        raise ValueError(f"DDIM: eta must be in [0, 1], got {eta!r}")
    if len(grid) == 0:
        raise ValueError("DDIM: the step grid is empty")
    ab = alpha_bar.detach().to("cpu", torch.float64).tolist()
    T = len(ab)
    steps = []
    for t, t_next in grid:
        if not (0 <= t < T and -1 <= t_next < t):
            raise ValueError(f"DDIM: grid pair (t={t}, t_next={t_next}) needs 0 <= t < {T} and -1 <= t_next < t")
        ab_t = ab[t]
        ab_next = ab[t_next] if t_next >= 0 else 1.0
        # sigma = eta sqrt((1 - ab_t/ab_next)(1 - ab_next)/(1 - ab_t)), c = sqrt(1 - ab_next - sigma^2)
        sigma = eta * math.sqrt((1.0 - ab_t / ab_next) * (1.0 - ab_next) / (1.0 - ab_t))
        c = math.sqrt(max(1.0 - ab_next - sigma**2, 0.0))
        steps.append(DDIMStep(t, t_next, math.sqrt(ab_t), math.sqrt(1.0 - ab_t), math.sqrt(ab_next), c, sigma))
    return steps


def sample_ddim(
    denoise: Denoiser,
    y_T: torch.Tensor,
    grid: Sequence[tuple[int, int]],
    alpha_bar: torch.Tensor,
    *,
    eta: float = 1.0,
    noise: NoiseFn | None = None,
    clamp: float | None = 1.1,
    callback: StepCallback | None = None,
    return_steps: bool = False,
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """DDIM with x0-prediction from y_T (N, ...): returns y0 and, with return_steps, (K, N, ...) y0_hats.

    Per step: the denoiser sees y_t clamped to [-clamp, clamp], its y0_hat is clamped too;
    ``eps_hat = (y_t - sqrt(ab_t) y0_hat) / sqrt(1 - ab_t)`` uses the state y_t itself (as the public
    D3DP/DRPose code does: the clamp bounds the network input only);
    ``y_next = sqrt(ab_next) y0_hat + c eps_hat + sigma z``; at t_next = -1 the result is y0_hat.
    """
    steps = ddim_steps(grid, alpha_bar, eta)
    y = y_T
    y0_hats = []
    for i, st in enumerate(steps):
        y_in = y.clamp(-clamp, clamp) if clamp is not None else y
        y0_hat = denoise(y_in, st.t)
        if y0_hat.shape != y.shape:
            raise ValueError(f"DDIM: denoise returned shape {tuple(y0_hat.shape)}, expected {tuple(y.shape)}")
        if clamp is not None:
            y0_hat = y0_hat.clamp(-clamp, clamp)
        if st.t_next < 0:
            y = y0_hat
        else:
            eps_hat = (y - st.sqrt_ab * y0_hat) / st.sqrt_one_minus_ab
            y = st.sqrt_ab_next * y0_hat + st.c * eps_hat
            if st.sigma > 0.0:
                z = noise(i) if noise is not None else torch.randn_like(y)
                if z.shape != y.shape:
                    raise ValueError(f"DDIM: noise({i}) has shape {tuple(z.shape)}, expected {tuple(y.shape)}")
                y = y + st.sigma * z
        if return_steps:
            y0_hats.append(y0_hat)
        if callback is not None:
            callback({"step": i, "t": st.t, "y0_hat": y0_hat, "total": len(steps)})
    if return_steps:
        return y, torch.stack(y0_hats)  # (K, N, ...)
    return y


Sampler = Callable[..., "torch.Tensor | tuple[torch.Tensor, torch.Tensor]"]
SAMPLERS: dict[str, Sampler] = {"ddim": sample_ddim}
