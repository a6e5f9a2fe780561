"""The DRPose refiner: SGCT (GraFormer-style graph transformer, DiT-conditioned) with the PRM gate
(docs/method.md#refiner).

``forward(y_t, y_bar, x, t) -> y0_hat`` (x0-prediction). Hidden state is joint-major (J, B, C).
With ``window`` T > 1 the 2D condition ``x`` is a window of T frames (B, T, 17, 2) around the refined frame
(``causal``: ending at it), stacked per joint into the condition's ChebConv (2T input channels): the temporal
refiner of docs/temporal.md; T = 1 is the paper's single-frame SGCT.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from drpose.geometry.skeleton import NUM_JOINTS
from drpose.models.dropout import Dropout
from drpose.models.graph import bone_adjacency, chebyshev_basis, graph_conv, mix_joints, sym_normalize
from drpose.models.layers import (
    JointSelfAttention,
    check_chunk,
    gated_residual,
    modulate,
    run_in_chunks,
    sinusoidal_embedding,
)
from drpose.models.registry import register_refiner

PRM_GATES = ("xy", "xyz")


class ChebConv(nn.Module):
    """Chebyshev graph convolution ``sum_k T_k X W_k + b`` on the skeleton (K=2: 3 terms)."""

    def __init__(self, in_dim: int, out_dim: int, order: int = 2) -> None:
        super().__init__()
        basis = chebyshev_basis(bone_adjacency(), order).to(torch.float32)  # (K+1, J, J)
        self.register_buffer("basis", basis, persistent=False)
        self.weight = nn.Parameter(torch.empty(order + 1, in_dim, out_dim))
        self.bias = nn.Parameter(torch.zeros(out_dim))
        # Xavier-normal with the fans torch computes for the reference (K+1, 1, in, out) layout.
        nn.init.xavier_normal_(self.weight.data.view(order + 1, 1, in_dim, out_dim))

    def forward(self, x: Tensor) -> Tensor:  # (J, B, Cin) -> (J, B, Cout)
        j, b, cin = x.shape
        if cin > self.weight.shape[-1]:  # narrow output: project first
            return graph_conv(x, self.basis, self.weight).add_(self.bias)
        # T0 = I: X W0 + b, then (T_k X) W_k accumulated in place (no layout copy).
        x2 = x.reshape(j, b * cin)
        mixed = (self.basis[1:].reshape(-1, j) @ x2).view(-1, j * b, cin)  # (K, J*B, Cin)
        out = torch.addmm(self.bias, x2.view(j * b, cin), self.weight[0])
        for k in range(mixed.shape[0]):
            out.addmm_(mixed[k], self.weight[k + 1].to(out.dtype))  # autocast leaves in-place ops alone
        return out.view(j, b, -1)


class GraphFeedForward(nn.Module):
    """Two graph convs over one learnable adjacency (init I, normalised D^-1/2 A D^-1/2), ReLU between."""

    def __init__(self, dim: int, hidden: int, num_joints: int = NUM_JOINTS) -> None:
        super().__init__()
        self.adjacency = nn.Parameter(torch.eye(num_joints))
        self.fc1 = nn.Linear(dim, hidden)
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: Tensor) -> Tensor:  # (J, B, C)
        lap = sym_normalize(self.adjacency.float()).to(x.dtype)  # normalised in fp32, also under bf16 weights
        h = F.relu(self.fc1(mix_joints(x, lap)))  # (J, B, hidden)
        # fc2(L h) == L (h W2^T) + b2: mix after the projection, on the narrower side.
        return mix_joints(F.linear(h, self.fc2.weight), lap).add_(self.fc2.bias)


class ConditionedAttentionBlock(nn.Module):
    """Self-attention and graph feed-forward sublayers, each ``x + g * Drop(f(LN(x) (1 + s) + m))`` (DiT).

    LN is torch's LayerNorm; the reference's hand-written one divides by the unbiased std + eps, a
    constant rescale by sqrt((C-1)/C) that the affine weight absorbs.
    """

    def __init__(self, dim: int, num_heads: int, dropout: float) -> None:
        super().__init__()
        self.norm_attn = nn.LayerNorm(dim, eps=1e-6)
        self.attn = JointSelfAttention(dim, num_heads, qkv_bias=True, attn_drop=dropout)
        self.norm_ff = nn.LayerNorm(dim, eps=1e-6)
        self.ff = GraphFeedForward(dim, 2 * dim)
        # Both sublayers' Linear(SiLU(c)) -> (shift, scale, gate) as one GEMM.
        self.modulation = nn.Linear(dim, 6 * dim)
        self.drop = Dropout(dropout)

    def forward(self, x: Tensor, silu_c: Tensor) -> Tensor:
        """x (J, B, C); silu_c (J, U, C): one condition per group of B / U consecutive rows."""
        j, b, c = x.shape
        u = silu_c.shape[1]
        # One modulation GEMM per condition, broadcast over its group (no per-row copy).
        modulation = self.modulation(silu_c).unsqueeze(2)  # (J, U, 1, 6C)
        shift1, scale1, gate1, shift2, scale2, gate2 = modulation.chunk(6, dim=-1)

        def grouped(z: Tensor) -> Tensor:
            return z.view(j, u, b // u, c)  # (J, U, G, C)

        # x = x + gate * Dropout(sublayer(LN(x) * (1 + scale) + shift)), once per sublayer.
        a = self.attn(modulate(grouped(self.norm_attn(x)), shift1, scale1).view(j, b, c))
        x = gated_residual(grouped(x), gate1, grouped(self.drop(a))).view(j, b, c)
        f = self.ff(modulate(grouped(self.norm_ff(x)), shift2, scale2).view(j, b, c))
        return gated_residual(grouped(x), gate2, grouped(self.drop(f))).view(j, b, c)


class ResidualChebBlock(nn.Module):
    """``x + ReLU(Drop(ReLU(Cheb(ReLU(Drop(ReLU(Cheb(x))))))))``; ReLU(Drop(ReLU(z))) is Drop(ReLU(z))."""

    def __init__(self, dim: int, dropout: float, order: int = 2) -> None:
        super().__init__()
        self.cheb1 = ChebConv(dim, dim, order)
        self.cheb2 = ChebConv(dim, dim, order)
        self.drop = Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        h = self.drop(F.relu(self.cheb1(x)))
        return x + self.drop(F.relu(self.cheb2(h)))


@register_refiner("sgct_prm")
class SGCTRefiner(nn.Module):
    """SGCT with the optional pose refinement module (PRM); 1,113,002 parameters by default.

    ``prm_gate="xy"`` gates x and y as published (z is the SGCT's); ``"xyz"`` gates all three.
    In eval mode without gradients, batches run in slices of ``inference_chunk`` rows (same result).
    ``forward(..., group=G)`` takes one 2D pose and timestep per G consecutive rows (the H hypotheses of
    a sample): the conditioning (time embedding, 2D ChebConv, DiT modulations) is computed once per group.
    ``window`` T > 1: the 2D condition is the T frames' 2D (B, T, 17, 2) (``causal``: the window ends at the
    refined frame; recorded for the callers that build the windows, the model itself reads what it is given).
    """

    accepts_group = True  # drpose.diffusion.refine passes group=H
    casts_inputs = True  # inputs follow the weights' dtype: refine's bf16 runs a bf16 copy of the model
    compiles_slices = True  # sampler.compile: refine runs a copy whose row slice is torch.compile'd

    def __init__(
        self,
        dim: int = 96,
        num_layers: int = 5,
        num_heads: int = 4,
        dropout: float = 0.1,
        cheb_order: int = 2,
        prm: bool = True,
        prm_gate: str = "xy",
        prm_hidden: int = 1024,
        prm_dropout: float = 0.5,
        window: int = 1,
        causal: bool = False,
        inference_chunk: int = 256,
    ) -> None:
        super().__init__()
        if prm_gate not in PRM_GATES:
            raise ValueError(f"SGCTRefiner: prm_gate must be one of {PRM_GATES}, got {prm_gate!r}")
        if dim % 2:
            raise ValueError(f"SGCTRefiner: dim must be even (sinusoidal time embedding), got {dim}")
        if isinstance(window, bool) or not isinstance(window, int) or window < 1 or window % 2 == 0:
            raise ValueError(f"SGCTRefiner: window must be a positive odd number of frames, got {window!r}")
        self.dim = dim
        self.prm_gate = prm_gate
        self.window, self.causal = window, bool(causal)
        self.inference_chunk = check_chunk(inference_chunk, "SGCTRefiner")
        self.input_conv = ChebConv(6, dim, cheb_order)  # [y_bar, y_t] per joint
        self.cond_conv = ChebConv(2 * window, dim, cheb_order)  # 2D pose condition: T frames' (x, y) per joint
        self.time_mlp = nn.Sequential(nn.Linear(dim, 2 * dim), nn.SiLU(), nn.Linear(2 * dim, dim))
        self.attn_blocks = nn.ModuleList(ConditionedAttentionBlock(dim, num_heads, dropout) for _ in range(num_layers))
        self.cheb_blocks = nn.ModuleList(ResidualChebBlock(dim, dropout, cheb_order) for _ in range(num_layers))
        self.output_conv = ChebConv(dim, 3, cheb_order)
        self.compiled_slice = None  # set by compile_slices (drpose.diffusion.prepared), on copies only
        self.prm = None
        if prm:
            gated = 2 if prm_gate == "xy" else 3
            self.prm = nn.Sequential(
                nn.Linear(NUM_JOINTS * 6, prm_hidden), nn.GELU(), Dropout(prm_dropout),
                nn.Linear(prm_hidden, NUM_JOINTS * gated), nn.Sigmoid(),
            )

    @property
    def reads_window(self) -> bool:
        """Whether ``x`` is a window of frames (B, T, 17, 2): the callers pass ``pose_2d_window``."""
        return self.window > 1

    def intermediate(self, y_t: Tensor, y_bar: Tensor, x: Tensor, t: Tensor) -> Tensor:
        """The SGCT output ``y_mid`` (B, 17, 3), before the PRM gate; x (U, 17, 2) or a window (U, T, 17, 2),
        t (U,), U divides B."""
        dt = self.input_conv.weight.dtype  # inputs follow the weights: bf16 weights give bf16 activations
        h = self.input_conv(torch.cat([y_bar, y_t], dim=-1).transpose(0, 1).to(dt))  # (J, B, C)
        time = self.time_mlp(sinusoidal_embedding(t, self.dim).to(dt))  # (U, C)
        if x.dim() == 4:  # a window: frame t's (x, y) of joint j at channels 2t, 2t + 1 of joint j
            x = x.permute(0, 2, 1, 3).reshape(x.shape[0], NUM_JOINTS, -1)  # (U, 17, 2T)
        # c = MLP_t(sinusoidal(t)) + ChebConv(x); only SiLU(c) is used by the modulations.
        silu_c = F.silu(self.cond_conv(x.transpose(0, 1).to(dt)).add_(time))  # (J, U, C)
        for attn, cheb in zip(self.attn_blocks, self.cheb_blocks):
            h = cheb(attn(h, silu_c))
        return self.output_conv(h).transpose(0, 1)  # (B, J, 3), y_mid

    def gate(self, y_mid: Tensor, y_bar: Tensor) -> Tensor:
        """PRM: ``s * y_mid + (1 - s) * y_bar`` on the gated coordinates, s = MLP([y_mid, y_bar])."""
        b = y_mid.shape[0]
        # PRM: MLP over the flattened [y_mid, y_bar] (17 x 6 = 102 values) -> sigmoid gates.
        s = self.prm(torch.cat([y_mid, y_bar.to(y_mid.dtype)], dim=-1).reshape(b, -1)).view(b, NUM_JOINTS, -1)
        dt = torch.promote_types(y_mid.dtype, y_bar.dtype)  # bf16 y_mid and s, fp32 y_bar: the gate in fp32
        y_mid, y_bar, s = y_mid.to(dt), y_bar.to(dt), s.to(dt)
        if self.prm_gate == "xyz":
            return torch.lerp(y_bar, y_mid, s)
        return torch.cat([torch.lerp(y_bar[..., :2], y_mid[..., :2], s), y_mid[..., 2:]], dim=-1)

    def forward(self, y_t: Tensor, y_bar: Tensor, x: Tensor, t: Tensor, group: int = 1) -> Tensor:
        """``y0_hat`` (B, 17, 3) from noisy ``y_t`` (B, 17, 3), initial ``y_bar`` (B, 17, 3), 2D ``x`` and
        timesteps ``t``: (B, 17, 2) and (B,), or with ``group`` G, (B/G, 17, 2) and (B/G,) shared by each G
        consecutive rows; with ``window`` T > 1, x is (B, T, 17, 2) (or (B/G, T, 17, 2)). The root joint is
        not zeroed (the caller handles root-relativity)."""
        _check_inputs(y_t, y_bar, x, t, group, self.window)
        compiled = self.compiled_slice is not None and not self.training and not torch.is_grad_enabled()
        return run_in_chunks(self, self.compiled_slice if compiled else self._refine, self.inference_chunk,
                             y_t, y_bar, grouped=(x, t), group=group, pad=compiled)

    def compile_slices(self) -> None:
        """Use an inductor-compiled ``_refine`` for eval-mode slices (one shape: the last slice is padded).

        Freezing folds the weights into the graph as constants (prepacked GEMM weights), so only a copy whose
        weights never change may be compiled: drpose.diffusion.prepared makes such copies."""
        self.compiled_slice = torch.compile(self._refine, dynamic=False, options={"freezing": True})

    def _refine(self, y_t: Tensor, y_bar: Tensor, x: Tensor, t: Tensor) -> Tensor:
        y_mid = self.intermediate(y_t, y_bar, x, t)
        return y_mid if self.prm is None else self.gate(y_mid, y_bar)


@register_refiner("sgct")
class SGCTOnlyRefiner(SGCTRefiner):
    """:class:`SGCTRefiner` without the PRM by default: the SGCT output is the result."""

    def __init__(self, prm: bool = False, **kwargs: Any) -> None:
        super().__init__(prm=prm, **kwargs)


def _check_inputs(y_t: Tensor, y_bar: Tensor, x: Tensor, t: Tensor, group: int, window: int) -> None:
    where = "SGCTRefiner.forward"
    if y_t.dim() != 3 or tuple(y_t.shape[1:]) != (NUM_JOINTS, 3):
        raise ValueError(f"{where}: y_t expected shape (B, {NUM_JOINTS}, 3), got {tuple(y_t.shape)}")
    b = y_t.shape[0]
    if not isinstance(group, int) or group < 1 or b % group:
        raise ValueError(f"{where}: group must be an int >= 1 that divides B = {b}, got {group!r}")
    u, of = b // group, f"B = {b} from y_t" if group == 1 else f"B / group = {b} / {group}"
    if tuple(y_bar.shape) != (b, NUM_JOINTS, 3):
        raise ValueError(f"{where}: y_bar expected shape {(b, NUM_JOINTS, 3)} (B = {b} from y_t), got {tuple(y_bar.shape)}")
    x_shape = (u, NUM_JOINTS, 2) if window == 1 else (u, window, NUM_JOINTS, 2)
    for name, value, shape in (("x", x, x_shape), ("t", t, (u,))):
        if tuple(value.shape) != shape:
            raise ValueError(f"{where}: {name} expected shape {shape} ({of}), got {tuple(value.shape)}")
