"""Schedule, counter-based noise, DDIM sampler and the multi-hypothesis refinement pipeline
(docs/method.md#diffusion).

Expected numbers come from closed forms written out here (plain-Python float64), known test vectors
and invariants; the refiner is replaced by small stand-ins defined below.
"""

from __future__ import annotations

import inspect
import math
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from torch import nn

from drpose.diffusion import (
    SAMPLERS,
    GaussianDiffusion,
    cosine_alpha_bar,
    create_diffusion,
    refine,
    refine_naive,
    row_noise,
    sample_ddim,
    splitmix64,
)
from drpose.geometry.skeleton import flip_pose

from helpers import hypothesis_noise

REPO = Path(__file__).resolve().parents[2]


# ----------------------------------------------------------------------------------------------- helpers
def closed_form_alpha_bar(T: int = 1000, s: float = 0.008) -> list[float]:
    """alpha_bar_t = prod_{i<=t} (1 - min(1 - f(i+1)/f(i), 0.999)), f the cosine of Nichol & Dhariwal."""
    f = [math.cos(((t / T) + s) / (1 + s) * math.pi / 2) ** 2 for t in range(T + 1)]
    out, prod = [], 1.0
    for t in range(T):
        prod *= 1.0 - min(1.0 - f[t + 1] / f[t], 0.999)
        out.append(prod)
    return out


AB = closed_form_alpha_bar()


def random_poses(n: int, seed: int, scale: float = 0.3) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    y = torch.randn(n, 17, 3, generator=g) * scale
    y[:, 0] = 0.0
    return y


def random_2d(n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(n, 17, 2, generator=g) * 2 - 1


class OracleRefiner(nn.Module):
    """A perfect x0 predictor: returns the true pose, which the tests pass in as y_bar."""

    def forward(self, y_t, y_bar, x, t):
        return y_bar.clone()


class TinyMLP(nn.Module):
    """A row-wise, non-equivariant stand-in refiner (N,17,3),(N,17,3),(N,17,2),(N,) -> (N,17,3)."""

    def __init__(self, seed: int = 0) -> None:
        super().__init__()
        torch.manual_seed(seed)
        self.net = nn.Sequential(nn.Linear(17 * 8 + 1, 64), nn.Tanh(), nn.Linear(64, 51))

    def forward(self, y_t, y_bar, x, t):
        n = y_t.shape[0]
        h = torch.cat([y_t.reshape(n, -1), y_bar.reshape(n, -1), x.reshape(n, -1), t[:, None] / 1000.0], 1)
        return 0.5 * torch.tanh(self.net(h)).view(n, 17, 3)


class FlipEquivariant(nn.Module):
    """Exactly flip-equivariant: f(flip(y_t), flip(y_bar), flip(x)) = flip(f(y_t, y_bar, x))."""

    def forward(self, y_t, y_bar, x, t):
        x3 = torch.cat([x, torch.zeros_like(x[..., :1])], -1)  # (N, 17, 3), z = 0
        a = (1.0 / (1.0 + t.float() / 1000.0)).view(-1, 1, 1)
        mix = a * y_t + 0.7 * y_bar - 0.2 * x3 + 0.3 * y_t.mean(dim=1, keepdim=True)
        return 0.5 * torch.tanh(mix)


class CallRecorder(nn.Module):
    """Wraps a refiner and records the rows (and distinct conditions) of every call."""

    def __init__(self, inner: nn.Module) -> None:
        super().__init__()
        self.inner = inner
        self.accepts_group = getattr(inner, "accepts_group", False)
        self.rows: list[int] = []
        self.cond_rows: list[int] = []

    def forward(self, y_t, y_bar, x, t, *group):
        self.rows.append(y_t.shape[0])
        self.cond_rows.append(x.shape[0])
        return self.inner(y_t, y_bar, x, t, *group)


@pytest.fixture(scope="module")
def diffusion() -> GaussianDiffusion:
    return GaussianDiffusion(1000, 0.008, clamp=1.1)


@pytest.fixture(scope="module")
def mlp() -> TinyMLP:
    return TinyMLP().eval()


# ---------------------------------------------------------------------------------------------- schedule
def test_alpha_bar_matches_closed_form_with_clipped_betas():
    ab = cosine_alpha_bar(1000, 0.008)
    assert ab.dtype == torch.float64 and ab.shape == (1000,)
    torch.testing.assert_close(ab, torch.tensor(AB, dtype=torch.float64), rtol=1e-10, atol=0)
    assert abs(ab[499].item() - 0.494) < 1e-3  # docs/method.md#schedule-and-training
    assert abs(ab[999].item() - 2.4e-9) < 0.1e-9
    # Only the last beta is clipped: ab_998 = f(999) / f(0), ab_999 = ab_998 * (1 - 0.999).
    f = lambda t: math.cos(((t / 1000) + 0.008) / 1.008 * math.pi / 2) ** 2  # noqa: E731
    assert ab[998].item() == pytest.approx(f(999) / f(0), rel=1e-9)
    assert ab[999].item() == pytest.approx(f(999) / f(0) * 0.001, rel=1e-9)


def test_ddim_grid(diffusion):
    assert diffusion.ddim_grid(1) == [(999, -1)]
    assert diffusion.ddim_grid(2) == [(999, 499), (499, -1)]
    assert diffusion.ddim_grid(10) == [(999 - 100 * i, 899 - 100 * i) for i in range(9)] + [(99, -1)]
    full = diffusion.ddim_grid(1000)
    assert len(full) == 1000 and full[0] == (999, 998) and full[-1] == (0, -1)
    with pytest.raises(ValueError, match=r"K \(sampling steps\) must be an int in 1\.\.1000, got 0"):
        diffusion.ddim_grid(0)


def test_q_sample_statistics_before_clamping():
    dif = GaussianDiffusion(clamp=None)
    y0 = torch.tensor([0.5, -0.3, 0.1]).expand(17, 3)
    n = 4000
    for t in (0, 250, 499, 900):
        g = torch.Generator().manual_seed(t)
        noise = torch.randn(n, 17, 3, generator=g)
        y_t = dif.q_sample(y0.expand(n, 17, 3), torch.full((n,), t), noise)  # (n, 17, 3)
        mean_tol = 5 * math.sqrt((1 - AB[t]) / n) + 1e-6
        assert (y_t.mean(0) - math.sqrt(AB[t]) * y0).abs().max() < mean_tol
        assert (y_t.var(0) / (1 - AB[t]) - 1).abs().max() < 0.12  # 5 sigma of a variance over n draws


def test_q_sample_per_sample_t_and_clamp(diffusion):
    t = torch.tensor([0, 499, 999, 10])
    y0 = random_poses(4, 1)
    noise = torch.randn(4, 17, 3, generator=torch.Generator().manual_seed(2)) * 2
    y_t = diffusion.q_sample(y0, t, noise)
    for i, ti in enumerate(t.tolist()):
        expect = math.sqrt(AB[ti]) * y0[i].double() + math.sqrt(1 - AB[ti]) * noise[i].double()
        torch.testing.assert_close(y_t[i].double(), expect.clamp(-1.1, 1.1), rtol=0, atol=1e-6)
    assert y_t.abs().max() <= 1.1 and (noise.abs() > 1.1).any()
    with pytest.raises(ValueError, match=r"t must have shape \(4,\), got \(3,\)"):
        diffusion.q_sample(y0, t[:3], noise)


def test_sample_timesteps_uniform(diffusion):
    t = diffusion.sample_timesteps(20000, torch.Generator().manual_seed(0))
    assert t.dtype == torch.int64 and t.shape == (20000,)
    assert t.min() == 0 and t.max() == 999
    assert abs(t.double().mean().item() - 499.5) < 5 * 288.7 / math.sqrt(20000)


def test_create_diffusion_rejects_unknown_keys():
    assert create_diffusion(T=100, s=0.008, clamp=1.1).T == 100
    with pytest.raises(KeyError, match=r"unknown config key\(s\) \['steps'\]; expected keys among"):
        create_diffusion(steps=1000)


# ------------------------------------------------------------------------------------------------- noise
def test_splitmix64_known_vectors():
    # Reference outputs of splitmix64 from state 0: 0xE220A8397B1DCDAF, then 0x6E789E6AA1B965F4.
    state = torch.tensor([0, -7046029254386353131])  # 0 and 0x9E3779B97F4A7C15 as int64
    out = [v & (2**64 - 1) for v in splitmix64(state).tolist()]
    assert out == [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4]


def test_noise_is_standard_normal():
    z = hypothesis_noise(0, torch.arange(2000), 1, 0).flatten().double()  # 102,000 values
    n = z.numel()
    assert abs(z.mean().item()) < 5 / math.sqrt(n)
    assert abs(z.std().item() - 1) < 5 / math.sqrt(2 * n)
    # Kolmogorov-Smirnov against Phi: D < 1.95 / sqrt(n) (alpha = 0.001).
    zs, _ = torch.sort(z)
    cdf = 0.5 * (1 + torch.erf(zs / math.sqrt(2)))
    i = torch.arange(1, n + 1, dtype=torch.float64)
    d = torch.maximum(i / n - cdf, cdf - (i - 1) / n).max().item()
    assert d < 1.95 / math.sqrt(n)


def _corr(a: torch.Tensor, b: torch.Tensor) -> float:
    a, b = a.flatten().double(), b.flatten().double()
    return torch.corrcoef(torch.stack([a, b]))[0, 1].item()


def test_noise_neighbours_uncorrelated():
    ids = torch.arange(2001)
    z = hypothesis_noise(7, ids, 2, 3)  # (2001, 2, 17, 3)
    lim = 4 / math.sqrt(2000 * 51)
    assert abs(_corr(z[:-1, 0], z[1:, 0])) < lim  # neighbouring sample ids
    assert abs(_corr(z[:-1, 0], z[:-1, 1])) < lim  # neighbouring hypotheses
    assert abs(_corr(z[:, 0].flatten()[:-1], z[:, 0].flatten()[1:])) < 4 / math.sqrt(2001 * 51)  # elements
    z4 = hypothesis_noise(7, ids, 2, 4)
    assert abs(_corr(z[:, 0], z4[:, 0])) < lim  # neighbouring steps
    z_seed = hypothesis_noise(8, ids, 2, 3)
    assert abs(_corr(z[:, 0], z_seed[:, 0])) < lim  # neighbouring seeds


def test_noise_invariances():
    ids = torch.tensor([5, 123456789, 0, 42])
    a = hypothesis_noise(3, ids, 10, 2)
    assert torch.equal(a, hypothesis_noise(3, ids, 10, 2))  # pure function
    assert torch.equal(a, hypothesis_noise(3, ids, 200, 2)[:, :10])  # hypothesis i independent of H
    assert torch.equal(a[[3, 1]], hypothesis_noise(3, ids[[3, 1]], 10, 2))  # batch composition and size
    # A row-wise draw of (sample 123456789, hypothesis 7) is the same values.
    assert torch.equal(a[1, 7], row_noise(3, torch.tensor([123456789]), torch.tensor([7]), 2)[0])
    assert not torch.equal(a, hypothesis_noise(4, ids, 10, 2))  # seed matters
    assert a.shape == (4, 10, 17, 3) and a.dtype == torch.float32
    msg = r"sample_ids must be a 1-D int64 tensor, got shape \(4,\) dtype torch.float32"
    with pytest.raises(ValueError, match=msg):
        hypothesis_noise(0, ids.float(), 1, 0)


# ----------------------------------------------------------------------------------------------- sampler
def test_ddim_one_step_matches_the_update_equation():
    """A single step (999 -> 499) of a denoiser that returns a fixed pose P, by hand (docs/method.md#ddim-sampling)."""
    P = random_poses(3, 3)
    y_T = torch.randn(3, 17, 3, generator=torch.Generator().manual_seed(4)) * 1.5  # some |y| > 1.1
    z = torch.randn(3, 17, 3, generator=torch.Generator().manual_seed(5))
    seen = []

    def denoise(y_t, t):
        seen.append((t, y_t.abs().max().item()))
        return P

    y = sample_ddim(denoise, y_T, [(999, 499)], torch.tensor(AB, dtype=torch.float64), eta=1.0,
                    noise=lambda i: z, clamp=1.1)
    a, an = AB[999], AB[499]
    sigma = math.sqrt((1 - a / an) * (1 - an) / (1 - a))
    c = math.sqrt(1 - an - sigma**2)
    eps = (y_T.double() - math.sqrt(a) * P.double()) / math.sqrt(1 - a)  # state y_t, not the clamped input
    expect = math.sqrt(an) * P.double() + c * eps + sigma * z.double()
    torch.testing.assert_close(y.double(), expect, rtol=0, atol=1e-5)
    assert seen[0][0] == 999 and seen[0][1] == pytest.approx(1.1)  # the denoiser sees the clamped state


def test_ddim_two_steps_linear_denoiser_and_eta0():
    """y0_hat = 0.5 y_t: two steps by hand; with eta = 0 no noise is drawn and sigma = 0."""
    y_T = random_poses(2, 6, scale=0.5)
    ab = torch.tensor(AB, dtype=torch.float64)
    calls = []

    def noise(i):
        calls.append(i)
        return torch.zeros_like(y_T)

    y, steps = sample_ddim(lambda y_t, t: 0.5 * y_t, y_T, [(999, 499), (499, -1)], ab, eta=0.0, noise=noise,
                           return_steps=True)
    a, an = AB[999], AB[499]
    assert (y_T.abs() > 1.1).any()
    x0 = 0.5 * y_T.double().clamp(-1.1, 1.1)  # the denoiser sees the clamped state
    y1 = math.sqrt(an) * x0 + math.sqrt(1 - an) * (y_T.double() - math.sqrt(a) * x0) / math.sqrt(1 - a)
    torch.testing.assert_close(y.double(), 0.5 * y1.clamp(-1.1, 1.1), rtol=0, atol=1e-6)
    assert calls == [] and steps.shape == (2, 2, 17, 3)
    torch.testing.assert_close(steps[0].double(), x0, rtol=0, atol=1e-7)
    assert torch.equal(steps[-1], y)


def test_sampler_callback_and_errors():
    log = []
    y_T = torch.zeros(1, 17, 3)
    ab = torch.tensor(AB, dtype=torch.float64)
    sample_ddim(lambda y, t: y, y_T, GaussianDiffusion().ddim_grid(3), ab, callback=log.append)
    assert [(d["step"], d["t"], d["total"]) for d in log] == [(0, 999, 3), (1, 665, 3), (2, 332, 3)]
    assert SAMPLERS["ddim"] is sample_ddim
    with pytest.raises(ValueError, match=r"eta must be in \[0, 1\], got 1.5"):
        sample_ddim(lambda y, t: y, y_T, [(999, -1)], ab, eta=1.5)
    with pytest.raises(ValueError, match=r"denoise returned shape \(1, 17, 2\), expected \(1, 17, 3\)"):
        sample_ddim(lambda y, t: y[..., :2], y_T, [(999, -1)], ab)
    with pytest.raises(ValueError, match=r"grid pair \(t=499, t_next=499\)"):
        sample_ddim(lambda y, t: y, y_T, [(499, 499)], ab)


# ------------------------------------------------------------------------------------------------ refine
@pytest.mark.parametrize("H,K,flip", [(1, 1, False), (3, 2, True), (5, 10, True), (2, 10, False)])
def test_perfect_predictor_returns_the_truth(diffusion, H, K, flip):
    truth = random_poses(4, 10)
    hyps = refine(OracleRefiner().eval(), random_2d(4, 11), truth, diffusion, H=H, K=K, flip=flip)
    assert hyps.shape == (4, H, 17, 3)
    assert torch.equal(hyps, truth[:, None].expand(4, H, 17, 3))


def test_flip_tta_of_an_equivariant_model_changes_nothing(diffusion):
    x, y_bar = random_2d(5, 12), random_poses(5, 13)
    on = refine(FlipEquivariant().eval(), x, y_bar, diffusion, H=3, K=3, flip=True)
    off = refine(FlipEquivariant().eval(), x, y_bar, diffusion, H=3, K=3, flip=False)
    torch.testing.assert_close(on, off, rtol=0, atol=1e-6)


def test_flipped_pass_uses_y_bar_flipped(diffusion):
    """Oracle output y_bar; mirrored pass gets flip(y_bar) + d -> 0.5 (y_bar + flip(flip(y_bar) + d))."""
    y_bar = random_poses(2, 14)
    d = torch.full_like(y_bar, 0.02)
    hyps = refine(OracleRefiner().eval(), random_2d(2, 15), y_bar, diffusion, H=2, K=1, flip=True,
                  y_bar_flipped=flip_pose(y_bar) + d)
    expect = y_bar + 0.5 * flip_pose(d)
    torch.testing.assert_close(hyps, expect[:, None].expand(2, 2, 17, 3), rtol=0, atol=1e-7)


def test_seed_and_hypothesis_index_determinism(diffusion, mlp):
    x, y_bar = random_2d(2, 16), random_poses(2, 17)
    a = refine(mlp, x, y_bar, diffusion, H=10, K=2, seed=5)
    assert torch.equal(a, refine(mlp, x, y_bar, diffusion, H=10, K=2, seed=5))
    assert not torch.allclose(a, refine(mlp, x, y_bar, diffusion, H=10, K=2, seed=6))
    b = refine(mlp, x, y_bar, diffusion, H=200, K=2, seed=5)
    torch.testing.assert_close(b[:, :10], a, rtol=0, atol=1e-6)
    assert (a[:, 0] - a[:, 1]).abs().max() > 1e-3  # hypotheses differ


def test_chunk_size_and_batch_composition_do_not_change_results(diffusion, mlp):
    x, y_bar = random_2d(6, 18), random_poses(6, 19)
    ids = torch.arange(100, 106)
    ref = refine(mlp, x, y_bar, diffusion, H=4, K=3, sample_ids=ids)
    for chunk in (2, 7, 10, 48):
        got = refine(mlp, x, y_bar, diffusion, H=4, K=3, sample_ids=ids, chunk_rows=chunk)
        torch.testing.assert_close(got, ref, rtol=0, atol=1e-6)
    sub = refine(mlp, x[[4, 1]], y_bar[[4, 1]], diffusion, H=4, K=3, sample_ids=ids[[4, 1]])
    torch.testing.assert_close(sub, ref[[4, 1]], rtol=0, atol=1e-6)


def test_rows_per_refiner_call(diffusion, mlp):
    """All B*H rows and both flip passes in one call per step; chunk_rows caps every call."""
    rec = CallRecorder(mlp).eval()
    refine(rec, random_2d(3, 20), random_poses(3, 21), diffusion, H=5, K=2, flip=True)
    assert rec.rows == [30, 30]
    rec.rows.clear()
    refine(rec, random_2d(3, 20), random_poses(3, 21), diffusion, H=5, K=2, flip=True, chunk_rows=8)
    assert rec.rows == [8, 8, 8, 8, 8, 8, 6, 6]  # 15 rows in chunks of 4, 4, 4, 3, two passes each


@pytest.mark.parametrize("flip", [True, False])
def test_batched_equals_naive(diffusion, mlp, flip):
    x, y_bar = random_2d(4, 22), random_poses(4, 23)
    ids = torch.tensor([9, 3, 77, 1])
    a = refine(mlp, x, y_bar, diffusion, H=6, K=3, flip=flip, seed=2, sample_ids=ids)
    b = refine_naive(mlp, x, y_bar, diffusion, H=6, K=3, flip=flip, seed=2, sample_ids=ids)
    torch.testing.assert_close(a, b, rtol=0, atol=1e-6)


@pytest.mark.parametrize("flip", [True, False])
def test_batched_sgct_equals_naive(diffusion, flip):
    """SGCT in refine() conditions once per sample and pass (group=H); the naive loop once per row."""
    from drpose.models.registry import build_refiner

    torch.manual_seed(0)
    sgct = build_refiner("sgct_prm", inference_chunk=8).eval()
    x, y_bar = random_2d(3, 26), random_poses(3, 27)
    rec = CallRecorder(sgct).eval()
    a = refine(rec, x, y_bar, diffusion, H=5, K=2, flip=flip, seed=1, chunk_rows=12)
    b = refine_naive(sgct, x, y_bar, diffusion, H=5, K=2, flip=flip, seed=1)
    torch.testing.assert_close(a, b, rtol=0, atol=1e-5)
    # chunk_rows=12 with flip: chunks of 5 rows (one sample), else 10 (two); one condition per 5 rows
    assert rec.rows == ([10] * 6 if flip else [10, 10, 5, 5]) and rec.cond_rows == [n // 5 for n in rec.rows]


@pytest.mark.parametrize("flip", [True, False])
def test_window_refiner_in_refine_equals_naive(diffusion, flip):
    """A refiner conditioned on 3 frames: refine() gathers and mirrors the (B, T, 17, 2) windows per chunk as
    the naive loop does per pass (flip mirrors every frame of the window)."""
    from drpose.models.registry import build_refiner

    torch.manual_seed(0)
    sgct = build_refiner("sgct_prm", dim=32, num_layers=2, window=3, inference_chunk=8).eval()
    x, y_bar = 0.5 * torch.randn(3, 3, 17, 2), random_poses(3, 27)
    a = refine(sgct, x, y_bar, diffusion, H=4, K=2, flip=flip, seed=1, chunk_rows=12)
    b = refine_naive(sgct, x, y_bar, diffusion, H=4, K=2, flip=flip, seed=1)
    torch.testing.assert_close(a, b, rtol=0, atol=1e-5)
    reordered = refine_naive(sgct, x.flip(1), y_bar, diffusion, H=4, K=2, flip=flip, seed=1)
    assert not torch.allclose(a, reordered)  # the order of the window's frames matters


def test_return_steps(diffusion, mlp):
    x, y_bar = random_2d(3, 24), random_poses(3, 25)
    hyps, steps = refine(mlp, x, y_bar, diffusion, H=4, K=5, return_steps=True, chunk_rows=6)
    assert steps.shape == (3, 5, 4, 17, 3)
    assert torch.equal(steps[:, -1], hyps)
    _, steps_big = refine(mlp, x, y_bar, diffusion, H=4, K=5, return_steps=True)
    torch.testing.assert_close(steps, steps_big, rtol=0, atol=1e-6)


def test_bf16_close_to_fp32(diffusion, mlp):
    x, y_bar = random_2d(4, 26), random_poses(4, 27)
    a = refine(mlp, x, y_bar, diffusion, H=3, K=2, precision="fp32")
    b = refine(mlp, x, y_bar, diffusion, H=3, K=2, precision="bf16")
    assert b.dtype == torch.float32
    assert (a - b).abs().max() < 0.03 and not torch.equal(a, b)


def test_refine_input_errors(diffusion, mlp):
    x, y_bar = random_2d(2, 28), random_poses(2, 29)
    with pytest.raises(ValueError, match=r"y_bar must have shape \(2, 17, 3\) like x, got \(3, 17, 3\)"):
        refine(mlp, x, random_poses(3, 0), diffusion, H=1, K=1)
    with pytest.raises(ValueError, match=r"x must have shape \(B, 17, 2\) or a window \(B, T, 17, 2\), got \(2, 16, 2\)"):
        refine(mlp, x[:, :16], y_bar, diffusion, H=1, K=1)
    msg = r"sample_ids must be a \(2,\) int64 tensor, got shape \(2,\) dtype torch.int32"
    with pytest.raises(ValueError, match=msg):
        refine(mlp, x, y_bar, diffusion, H=1, K=1, sample_ids=torch.tensor([0, 1], dtype=torch.int32))
    with pytest.raises(KeyError, match=r"unknown sampler 'euler'; available: \['ddim'\]"):
        refine(mlp, x, y_bar, diffusion, H=1, K=1, method="euler")
    with pytest.raises(ValueError, match=r"precision must be one of \('fp32', 'bf16'\), got 'fp16'"):
        refine(mlp, x, y_bar, diffusion, H=1, K=1, precision="fp16")
    with pytest.raises(ValueError, match=r"chunk_rows must be an int >= 2 \(flip=True\), got 1"):
        refine(mlp, x, y_bar, diffusion, H=1, K=1, chunk_rows=1)
    with pytest.warns(UserWarning, match="refiner is in training mode"):
        refine(TinyMLP().train(), x, y_bar, diffusion, H=1, K=1)


def test_sampler_configs_are_refine_keywords():
    params = inspect.signature(refine).parameters
    default = OmegaConf.load(REPO / "conf" / "sampler" / "default.yaml")
    single = OmegaConf.merge(default, OmegaConf.load(REPO / "conf" / "sampler" / "single.yaml"))
    single.pop("defaults")
    for cfg in (default, single):
        # `stop` picks the reported step (drpose.evaluation.stopping_step) and `noise` the ids that key the noise
        # (drpose.lit.drpose_module.noise_ids): both are taken out before refine is called.
        unknown = [k for k in cfg if k not in ("stop", "noise")
                   and (k not in params or params[k].kind is not inspect.Parameter.KEYWORD_ONLY)]
        assert unknown == []
    assert (single.H, single.K) == (1, 1)


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_refine_on_cuda(diffusion, mlp):
    x, y_bar = random_2d(8, 30), random_poses(8, 31)
    ids = torch.arange(8) * 1000
    cpu = refine(mlp, x, y_bar, diffusion, H=4, K=3, sample_ids=ids)
    dev = torch.device("cuda")
    gpu = refine(TinyMLP().eval().to(dev), x.to(dev), y_bar.to(dev), GaussianDiffusion().to(dev), H=4, K=3,
                 sample_ids=ids.to(dev))
    assert gpu.device.type == "cuda"
    torch.testing.assert_close(gpu.cpu(), cpu, rtol=0, atol=1e-4)
    noise_cpu = hypothesis_noise(1, ids, 3, 2)
    torch.testing.assert_close(hypothesis_noise(1, ids.to(dev), 3, 2).cpu(), noise_cpu, rtol=0, atol=1e-6)
    gpu_bf16 = refine(TinyMLP().eval().to(dev), x.to(dev), y_bar.to(dev), GaussianDiffusion().to(dev), H=4, K=3,
                      sample_ids=ids.to(dev), precision="bf16")
    assert (gpu_bf16.cpu() - cpu).abs().max() < 0.05
