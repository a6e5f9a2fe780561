"""sampler.precision=bf16 on SGCT: a bf16 copy of the refiner (weights cast once, bf16 activations end to end),
checked against the fp32 reference within a tolerance; the fp32 path itself is tested equal to the naive loop
in test_diffusion.py."""

from __future__ import annotations

import pytest
import torch

from drpose.diffusion.prepared import prepared_refiner
from drpose.diffusion.refine import refine
from drpose.diffusion.schedule import GaussianDiffusion
from drpose.models.sgct import SGCTRefiner


@pytest.fixture(scope="module")
def sgct():
    torch.manual_seed(0)
    model = SGCTRefiner(dim=16, num_layers=2, num_heads=2, prm_hidden=32).eval()
    with torch.no_grad():  # non-trivial gates and adjacency
        for p in model.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return model


def inputs(b: int, seed: int):
    g = torch.Generator().manual_seed(seed)
    return 0.3 * torch.randn(b, 17, 2, generator=g), 0.3 * torch.randn(b, 17, 3, generator=g)


def test_bf16_copy_leaves_the_model_alone(sgct):
    copy16 = prepared_refiner(sgct, "bf16", compile=False)
    assert {p.dtype for p in copy16.parameters()} == {torch.bfloat16}
    assert {b.dtype for b in copy16.buffers() if b.is_floating_point()} == {torch.bfloat16}
    assert {p.dtype for p in sgct.parameters()} == {torch.float32}
    x, y_bar = inputs(3, 1)
    refine(sgct, x, y_bar, GaussianDiffusion(), H=2, K=1, precision="bf16")
    assert {p.dtype for p in sgct.parameters()} == {torch.float32}


def test_bf16_refiner_pass_within_bf16_rounding_of_fp32(sgct):
    """One pass of the bf16 copy against fp32: the error of 8-bit mantissas (~2^-8 relative) through the
    network, far below the pose scale, and the output comes back in the dtype of y_bar (fp32 gate)."""
    x, y_bar = inputs(6, 2)
    y_t = 0.5 * torch.randn(6, 17, 3, generator=torch.Generator().manual_seed(3))
    t = torch.tensor([5, 100, 400, 700, 900, 999])
    with torch.inference_mode():
        ref = sgct(y_t, y_bar, x, t)
        out = prepared_refiner(sgct, "bf16", compile=False)(y_t, y_bar, x, t)
    assert out.dtype == torch.float32
    err = (out - ref).abs().max().item()
    assert 0.0 < err < 0.02 * ref.abs().max().item() + 1e-3


def test_bf16_refine_close_to_fp32(sgct):
    x, y_bar = inputs(5, 4)
    diffusion = GaussianDiffusion()
    a = refine(sgct, x, y_bar, diffusion, H=3, K=3, precision="fp32", seed=2)
    b = refine(sgct, x, y_bar, diffusion, H=3, K=3, precision="bf16", seed=2)
    assert b.dtype == torch.float32 and not torch.equal(a, b)
    assert (a - b).abs().max() < 0.02  # metres; fp32 vs fp32 with other chunking is exact (test_diffusion)
    # The mean pose of the hypotheses moves much less than single coordinates can.
    assert (a.mean(1) - b.mean(1)).norm(dim=-1).mean() < 0.005


def test_bf16_refine_under_inference_mode(sgct):
    """Lightning's test loop runs test_step under inference_mode: the copy is made there too, same result."""
    x, y_bar = inputs(2, 5)
    diffusion = GaussianDiffusion()
    with torch.inference_mode():
        inside = refine(sgct, x, y_bar, diffusion, H=2, K=2, precision="bf16")
    assert torch.equal(inside, refine(sgct, x, y_bar, diffusion, H=2, K=2, precision="bf16"))


def test_bf16_attention_is_softmax_attention():
    """The eval-mode bf16 attention against the definition computed in float64 by hand."""
    from drpose.models.layers import bf16_attention

    g = torch.Generator().manual_seed(5)
    q, k, v = (torch.randn(3, 2, 17, 8, generator=g) for _ in range(3))
    w = torch.exp((q.double() @ k.double().transpose(-1, -2)) / 8 ** 0.5)
    expected = (w / w.sum(-1, keepdim=True)) @ v.double()
    out = bf16_attention(q.bfloat16(), k.bfloat16(), v.bfloat16())
    assert out.dtype == torch.bfloat16
    assert (out.double() - expected).abs().max() < 0.05  # bf16 inputs: ~2^-8 relative per product
    assert torch.allclose(bf16_attention(q, k, v).double(), expected, atol=1e-5)  # exact in fp32
