"""The refiner as the sampler runs it: fp32 as given, or a bf16 copy, optionally ``torch.compile``d, made once.

``refine`` used to deep-copy the refiner to bf16 on every call (once per eval batch). Here the copy, and the
compiled graph of its row slice, are made once and kept while the weights stay the same (keyed by each
parameter's storage and in-place version counter, so an optimiser step or ``load_state_dict`` makes a new
one). ``compile=True`` applies to refiners that run in row slices (``compiles_slices``, SGCT): inductor
(``torch.compile(dynamic=False)``) compiles the slice function for one slice shape, fusing the element-wise
chains around the GEMMs (modulation, LayerNorm, gated residuals, GELU; docs/benchmarks.md#compiled-sampler),
and the last slice of a batch is padded to that shape so that it does not trigger a recompile. The first call
for each (hypotheses per sample, dtype) pays the compile time (tens of seconds on a CPU).
"""

from __future__ import annotations

import copy
import weakref

import torch
from torch import nn

_CACHE: "weakref.WeakKeyDictionary[nn.Module, dict[tuple, nn.Module]]" = weakref.WeakKeyDictionary()


def weights_key(module: nn.Module) -> tuple:
    """Changes whenever a parameter or buffer is replaced or modified in place."""
    return tuple((t.data_ptr(), t._version, t.dtype, t.device) for t in (*module.parameters(), *module.buffers()))


def prepared_refiner(refiner, precision: str, compile: bool):
    """The module ``refine`` calls: ``refiner`` itself (fp32, eager), or a cached bf16 and/or compiled copy.

    bf16 applies to refiners with ``casts_inputs`` (their inputs follow the weights' dtype; others run under
    autocast in ``refine``); compile needs a refiner with ``compiles_slices`` (SGCT), else it is refused.
    """
    if compile and not (isinstance(refiner, nn.Module) and getattr(refiner, "compiles_slices", False)):
        raise ValueError(f"sampler.compile=true: the refiner {type(refiner).__name__} has no compiled row slice "
                         "(only SGCT refiners do); use sampler.compile=false")
    bf16 = precision == "bf16" and getattr(refiner, "casts_inputs", False)
    if not (bf16 or compile):
        return refiner
    key = (precision if bf16 else "fp32", compile, weights_key(refiner))
    entries = _CACHE.setdefault(refiner, {})
    if key not in entries:
        entries.clear()  # older weights: their copies are stale
        prepared = copy.deepcopy(refiner).eval()
        if bf16:
            prepared = prepared.to(torch.bfloat16)  # weights cast once, activations bf16 end to end
        if compile:
            prepared.compile_slices()
        entries[key] = prepared
    return entries[key]
