"""FLOP counting with ``torch.utils.flop_counter.FlopCounterMode``, completed with the kernels its registry lacks."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from torch.utils.flop_counter import FlopCounterMode, addmm_flop, sdpa_backward_flop_count, sdpa_flop_count


def _cpu_attention_flops(query, key, value, *args: Any, out_shape: Any = None, **kwargs: Any) -> int:
    return sdpa_flop_count(query, key, value)


def _cpu_attention_backward_flops(grad_out, query, key, value, *args: Any, out_shape: Any = None, **kwargs: Any) -> int:
    return sdpa_backward_flop_count(grad_out, query, key, value)


def _addmm_inplace_flops(self, a, b, *args: Any, out_shape: Any = None, **kwargs: Any) -> int:
    return addmm_flop(self, a, b)


# FlopCounterMode's registry (torch 2.13) lacks the CPU flash-attention kernels (counted as SDPA is) and the
# in-place addmm_ of the refiner's Chebyshev convolutions (counted as addmm).
MISSING_FLOP_FORMULAS = {
    torch.ops.aten._scaled_dot_product_flash_attention_for_cpu: _cpu_attention_flops,
    torch.ops.aten._scaled_dot_product_flash_attention_for_cpu_backward: _cpu_attention_backward_flops,
    torch.ops.aten.addmm_: _addmm_inplace_flops,
}


def flop_counter() -> FlopCounterMode:
    return FlopCounterMode(display=False, custom_mapping=MISSING_FLOP_FORMULAS)


def count_flops(fn: Callable[[], Any]) -> int:
    """FLOPs of one call of ``fn`` as ``FlopCounterMode`` counts them (matmul-like ops and attention)."""
    with flop_counter() as counter:
        fn()
    return counter.get_total_flops()
