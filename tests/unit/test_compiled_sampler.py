"""sampler.compile and the prepared-refiner cache: the compiled slice gives eager's result up to fp32
rounding, padded slices change nothing, and copies are remade exactly when the weights change."""

from __future__ import annotations

import pytest
import torch

from drpose.diffusion.prepared import prepared_refiner
from drpose.diffusion.refine import refine
from drpose.diffusion.schedule import GaussianDiffusion
from drpose.models.layers import run_in_chunks
from drpose.models.sgct import SGCTRefiner


def small_sgct(num_layers: int) -> SGCTRefiner:
    torch.manual_seed(0)
    model = SGCTRefiner(dim=16, num_layers=num_layers, num_heads=2, prm_hidden=32, inference_chunk=8).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return model


@pytest.fixture()
def sgct():
    return small_sgct(2)


class Recorder(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.shapes = []

    def fn(self, rows, grouped):
        self.shapes.append((len(rows), len(grouped)))
        return rows * 2 + grouped.repeat_interleave(3, dim=0)


def test_padded_slices_all_have_the_slice_shape_and_give_the_same_result():
    rec = Recorder().eval()
    rows, grouped = torch.arange(21.0).view(21, 1), torch.arange(7.0).view(7, 1) * 100
    expected = rows * 2 + grouped.repeat_interleave(3, dim=0)  # by hand: row r -> 2r + 100 (r // 3)
    with torch.inference_mode():
        out = run_in_chunks(rec, rec.fn, 8, rows, grouped=(grouped,), group=3, pad=True)
    assert torch.equal(out, expected)
    assert rec.shapes == [(6, 2)] * 4  # 21 rows in slices of 6 (whole groups of 3): 6, 6, 6, 3 padded to 6
    rec.shapes.clear()
    with torch.inference_mode():
        assert torch.equal(run_in_chunks(rec, rec.fn, 8, rows[:3], grouped=(grouped[:1],), group=3, pad=True),
                           expected[:3])
    assert rec.shapes == [(6, 2)]  # a batch smaller than one slice is padded too


def test_the_cache_is_kept_while_the_weights_stay_and_remade_after_a_step(sgct):
    assert prepared_refiner(sgct, "fp32", compile=False) is sgct
    first = prepared_refiner(sgct, "bf16", compile=False)
    assert prepared_refiner(sgct, "bf16", compile=False) is first
    assert {p.dtype for p in sgct.parameters()} == {torch.float32}
    with torch.no_grad():
        next(sgct.parameters()).add_(1.0)  # an in-place update, as an optimiser step
    second = prepared_refiner(sgct, "bf16", compile=False)
    assert second is not first
    assert torch.equal(next(second.parameters()), next(sgct.parameters()).to(torch.bfloat16))


def test_compiled_refine_equals_eager_up_to_fp32_rounding():
    sgct = small_sgct(1)  # one layer: the compile time grows with the graph
    g = torch.Generator().manual_seed(1)
    x, y_bar = 0.3 * torch.randn(5, 17, 2, generator=g), 0.3 * torch.randn(5, 17, 3, generator=g)
    diffusion = GaussianDiffusion()
    eager = refine(sgct, x, y_bar, diffusion, H=3, K=2, seed=4)
    compiled = refine(sgct, x, y_bar, diffusion, H=3, K=2, seed=4, compile=True)  # 30 rows: 6-row slices, padded
    assert compiled.shape == eager.shape and not compiled.requires_grad
    assert (compiled - eager).abs().max() < 1e-5  # metres: float32 rounding of fused kernels only
    assert prepared_refiner(sgct, "fp32", compile=True).compiled_slice is not None
    assert sgct.compiled_slice is None  # the given model is never compiled in place


def test_compile_must_be_a_bool(sgct):
    with pytest.raises(ValueError, match="compile must be true or false"):
        refine(sgct, torch.zeros(1, 17, 2), torch.zeros(1, 17, 3), GaussianDiffusion(), H=1, K=1, compile="yes")


def test_compile_is_refused_for_a_refiner_without_a_compiled_slice():
    def plain(y_t, y_bar, x, t):
        return y_bar

    with pytest.raises(ValueError, match="has no compiled row slice"):
        refine(plain, torch.zeros(1, 17, 2), torch.zeros(1, 17, 3), GaussianDiffusion(), H=1, K=1, compile=True)
