"""Cosine noise schedule, training-time noising and the DDIM step grid (docs/method.md#diffusion)."""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn


def cosine_alpha_bar(T: int = 1000, s: float = 0.008) -> torch.Tensor:
    """Cumulative signal level ``alpha_bar_t`` of the cosine schedule, float64 (T,).

    ``f(t) = cos^2(((t / T) + s) / (1 + s) * pi / 2)``; ``beta_t = min(1 - f(t + 1) / f(t), 0.999)``;
    ``alpha_bar_t = prod_{i <= t} (1 - beta_i)`` (Nichol & Dhariwal 2021, eq. 17), all in float64.
    """
    if not isinstance(T, int) or isinstance(T, bool) or T < 1:
        raise ValueError(f"cosine_alpha_bar: T must be a positive int, got {T!r}")
    if not s >= 0.0:
        raise ValueError(f"cosine_alpha_bar: offset s must be >= 0, got {s!r}")
    t = torch.arange(T + 1, dtype=torch.float64)  # (T + 1,)
    f = torch.cos(((t / T) + s) / (1.0 + s) * (math.pi / 2.0)) ** 2
    betas = torch.clamp(1.0 - f[1:] / f[:-1], min=0.0, max=0.999)  # (T,) clipped at 0.999
    return torch.cumprod(1.0 - betas, dim=0)  # (T,)


class GaussianDiffusion(nn.Module):
    """The forward process ``q(y_t | y_0)`` of a cosine schedule, and its DDIM step grid.

    ``alpha_bar`` (float64, CPU) is the master copy the samplers read as host scalars; the float32
    buffers ``sqrt_alpha_bar`` / ``sqrt_one_minus_alpha_bar`` follow the module's device for
    :meth:`q_sample`. They are derived from (T, s), so they are not saved in checkpoints.
    """

    sqrt_alpha_bar: torch.Tensor
    sqrt_one_minus_alpha_bar: torch.Tensor

    def __init__(self, T: int = 1000, s: float = 0.008, clamp: float | None = 1.1) -> None:
        super().__init__()
        if clamp is not None and not clamp > 0:
            raise ValueError(f"GaussianDiffusion: clamp must be > 0 or None, got {clamp!r}")
        self.T = T
        self.s = s
        self.clamp = clamp
        self.alpha_bar = cosine_alpha_bar(T, s)  # (T,) float64
        self.register_buffer("sqrt_alpha_bar", self.alpha_bar.sqrt().float(), persistent=False)
        self.register_buffer(
            "sqrt_one_minus_alpha_bar", (1.0 - self.alpha_bar).sqrt().float(), persistent=False
        )

    def q_sample(self, y0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """``y_t = sqrt(ab_t) y0 + sqrt(1 - ab_t) eps``, clamped to [-clamp, clamp].

        The forward process of docs/method.md#schedule-and-training. y0, noise: (B, ...); t: (B,) int64,
        one timestep per sample.
        """
        if noise.shape != y0.shape:
            raise ValueError(f"q_sample: noise shape {tuple(noise.shape)} != y0 shape {tuple(y0.shape)}")
        if t.ndim != 1 or t.shape[0] != y0.shape[0]:
            raise ValueError(f"q_sample: t must have shape ({y0.shape[0]},), got {tuple(t.shape)}")
        view = (-1,) + (1,) * (y0.ndim - 1)  # broadcast (B,) over the pose dims
        a = self.sqrt_alpha_bar[t].to(y0.dtype).view(view)
        b = self.sqrt_one_minus_alpha_bar[t].to(y0.dtype).view(view)
        y_t = a * y0 + b * noise
        if self.clamp is not None:
            y_t = y_t.clamp(-self.clamp, self.clamp)
        return y_t

    def sample_timesteps(
        self, B: int, generator: torch.Generator | None = None, device: torch.device | str | None = None
    ) -> torch.Tensor:
        """(B,) int64 timesteps, uniform in 0..T-1 (training)."""
        return torch.randint(0, self.T, (B,), generator=generator, device=device, dtype=torch.int64)

    def ddim_grid(self, K: int) -> list[tuple[int, int]]:
        """The K (t, t_next) pairs of ``reversed(linspace(-1, T-1, K+1).int())`` (docs/method.md#ddim-sampling).

        float32 linspace and truncation towards zero, as in the public code; the last t_next is -1.
        """
        if not isinstance(K, int) or isinstance(K, bool) or not 1 <= K <= self.T:
            raise ValueError(f"ddim_grid: K (sampling steps) must be an int in 1..{self.T}, got {K!r}")
        times = list(reversed(torch.linspace(-1, self.T - 1, K + 1).int().tolist()))
        return list(zip(times[:-1], times[1:]))

    def extra_repr(self) -> str:
        return f"T={self.T}, s={self.s}, clamp={self.clamp}"


def create_diffusion(**cfg: Any) -> GaussianDiffusion:
    """Build a :class:`GaussianDiffusion` from a config mapping with keys among ``T``, ``s``, ``clamp``."""
    allowed = {"T", "s", "clamp"}
    unknown = sorted(set(cfg) - allowed)
    if unknown:
        raise KeyError(f"create_diffusion: unknown config key(s) {unknown}; expected keys among {sorted(allowed)}")
    return GaussianDiffusion(**cfg)
