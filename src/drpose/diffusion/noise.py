"""Counter-based Gaussian noise: a pure function of (seed, sample id, hypothesis id, step, element).

Each value is hashed from its coordinates with the splitmix64 finaliser (Steele et al. 2014) on int64
tensors, then turned into a normal deviate by Box-Muller. Nothing depends on a global RNG state, the
batch composition, the batch size, the number of hypotheses drawn, or the device, so hypothesis ``i`` of
sample ``n`` is the same pose whether it is drawn with H=10 or H=200, alone or in any batch.

int64 arithmetic wraps modulo 2^64 in torch, so products are the unsigned ones; ``>>`` is arithmetic on
int64, so every right shift is masked to make it logical.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

_MASK64 = (1 << 64) - 1
_MASK32 = (1 << 32) - 1


def _signed(u: int) -> int:
    """An unsigned 64-bit constant as the int64 with the same bits."""
    u &= _MASK64
    return u - (1 << 64) if u >= 1 << 63 else u


_GAMMA = _signed(0x9E3779B97F4A7C15)  # golden-ratio increment of splitmix64
_MUL1 = _signed(0xBF58476D1CE4E5B9)
_MUL2 = _signed(0x94D049BB133111EB)


def _shr(z: torch.Tensor, k: int) -> torch.Tensor:
    """Logical right shift of int64 bits (torch's ``>>`` sign-extends)."""
    return (z >> k) & ((1 << (64 - k)) - 1)


def splitmix64(z: torch.Tensor) -> torch.Tensor:
    """splitmix64 output for states ``z`` (int64 tensor, bits read as uint64): add gamma, then finalise."""
    z = z + _GAMMA
    z = (z ^ _shr(z, 30)) * _MUL1
    z = (z ^ _shr(z, 27)) * _MUL2
    return z ^ _shr(z, 31)


def _splitmix64_int(z: int) -> int:
    """splitmix64 on a Python int (exact mod 2^64) for the scalar levels of the key."""
    z = (z + 0x9E3779B97F4A7C15) & _MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    return z ^ (z >> 31)


def _check_ids(name: str, ids: torch.Tensor) -> None:
    if ids.ndim != 1 or ids.dtype != torch.int64:
        raise ValueError(f"{name} must be a 1-D int64 tensor, got shape {tuple(ids.shape)} dtype {ids.dtype}")


def row_noise(
    seed: int,
    sample_ids: torch.Tensor,
    hypothesis_ids: torch.Tensor,
    step: int,
    shape: Sequence[int] = (17, 3),
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """Standard normal noise for N (sample, hypothesis) rows at one step: (N,) ids -> (N, *shape).

    Row r holds the deviates of (seed, sample_ids[r], hypothesis_ids[r], step, element e) for
    e = 0..prod(shape)-1, on the ids' device.
    """
    _check_ids("row_noise: sample_ids", sample_ids)
    _check_ids("row_noise: hypothesis_ids", hypothesis_ids)
    if sample_ids.shape != hypothesis_ids.shape or sample_ids.device != hypothesis_ids.device:
        raise ValueError(
            f"row_noise: sample_ids {tuple(sample_ids.shape)} on {sample_ids.device} and hypothesis_ids "
            f"{tuple(hypothesis_ids.shape)} on {hypothesis_ids.device} must match in shape and device"
        )
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ValueError(f"row_noise: seed must be an int, got {seed!r}")
    if not isinstance(step, int) or step < 0:
        raise ValueError(f"row_noise: step must be an int >= 0, got {step!r}")
    n_el = math.prod(shape)
    # Key chain: each level hashes the previous key plus (counter + 1) * gamma (a bijection of the counter).
    key = _splitmix64_int(seed & _MASK64)
    key = _splitmix64_int(key + (step + 1) * 0x9E3779B97F4A7C15)
    h = splitmix64(_signed(key) + (sample_ids + 1) * _GAMMA)  # (N,)
    h = splitmix64(h + (hypothesis_ids + 1) * _GAMMA)  # (N,)
    el = torch.arange(1, n_el + 1, dtype=torch.int64, device=sample_ids.device) * _GAMMA  # (E,)
    h = splitmix64(h[:, None] + el)  # (N, E)
    # Box-Muller on two 32-bit uniforms from the high and low halves: u1 in (0, 1), u2 in [0, 1).
    u1 = (_shr(h, 32).double() + 0.5) * 2.0**-32
    u2 = (h & _MASK32).double() * 2.0**-32
    z = torch.sqrt(-2.0 * torch.log(u1)) * torch.cos((2.0 * math.pi) * u2)  # (N, E)
    return z.to(dtype).view(-1, *shape)
