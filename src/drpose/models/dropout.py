"""Dropout whose CPU masks cost a quarter of ``nn.Dropout``'s random draws (speed: docs/benchmarks.md).

torch's CPU dropout draws one Mersenne-Twister number per element (``bernoulli_``). Here one 64-bit
draw gives four 16-bit lanes, each compared with a threshold, so an element is dropped with probability
``round(p * 65536) / 65536`` (within 8e-6 of ``p``) and kept ones are scaled by ``1 / (1 - p)``. On other
devices this is ``F.dropout`` (fused kernels there).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

_LANES = 4  # int16 lanes per int64 draw
_INT64 = torch.iinfo(torch.int64)


def keep_mask(shape: torch.Size, p: float, device: torch.device) -> Tensor:
    """Bool mask of ``shape``: True (keep) with probability 1 - round(p * 65536) / 65536."""
    n = shape.numel()
    words = torch.empty(-(-n // _LANES), dtype=torch.int64, device=device).random_(_INT64.min, _INT64.max)
    lanes = words.view(torch.int16)[:n].view(shape)  # uniform on [-32768, 32767]
    return lanes >= round(p * 65536) - 32768


def dropout(x: Tensor, p: float, training: bool = True) -> Tensor:
    """``F.dropout(x, p, training)`` with :func:`keep_mask` masks on CPU."""
    if not training or p == 0.0:
        return x
    if x.device.type != "cpu" or p >= 1.0:
        return F.dropout(x, p, training)
    return x * torch.where(keep_mask(x.shape, p, x.device), 1.0 / (1.0 - p), 0.0).to(x.dtype)


class Dropout(nn.Module):
    """``nn.Dropout(p)`` backed by :func:`dropout` (no parameters, no state)."""

    def __init__(self, p: float = 0.5) -> None:
        super().__init__()
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"Dropout: p must be in [0, 1], got {p}")
        self.p = float(p)

    def forward(self, x: Tensor) -> Tensor:
        return dropout(x, self.p, self.training)

    def extra_repr(self) -> str:
        return f"p={self.p}"
