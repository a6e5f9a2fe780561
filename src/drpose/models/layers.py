"""Building blocks shared by the networks; all take joint-major tensors ``(J, B, C)`` (see graph.py)."""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from drpose.geometry.skeleton import NUM_JOINTS
from drpose.models.dropout import Dropout


class DropPath(nn.Module):
    """Stochastic depth: drop a residual branch for whole samples (batch axis 1 of (J, B, C))."""

    def __init__(self, p: float = 0.0) -> None:
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"DropPath: p must be in [0, 1), got {p}")
        self.p = p

    def forward(self, x: Tensor) -> Tensor:
        if not self.training or self.p == 0.0:
            return x
        keep = x.new_empty(1, x.shape[1], *([1] * (x.dim() - 2))).bernoulli_(1.0 - self.p)
        return x * keep.div_(1.0 - self.p)

    def extra_repr(self) -> str:
        return f"p={self.p}"


class FeedForward(nn.Sequential):
    """``Linear -> act -> Dropout -> Linear -> Dropout`` (the ViT/timm MLP)."""

    def __init__(
        self, dim: int, hidden: int, out: int | None = None, act: type[nn.Module] = nn.GELU, drop: float = 0.0
    ) -> None:
        super().__init__(
            nn.Linear(dim, hidden), act(), Dropout(drop), nn.Linear(hidden, out or dim), Dropout(drop)
        )


class JointBatchNorm(nn.BatchNorm1d):
    """BatchNorm over channels, statistics over joints and samples (BatchNorm2d on (B, C, 1, J))."""

    def forward(self, x: Tensor) -> Tensor:  # (J, B, C)
        return super().forward(x.reshape(-1, x.shape[-1])).view_as(x)


class JointSelfAttention(nn.Module):
    """Multi-head self-attention across joints with ``F.scaled_dot_product_attention``."""

    def __init__(
        self, dim: int, num_heads: int, qkv_bias: bool = True, attn_drop: float = 0.0, proj_drop: float = 0.0
    ) -> None:
        super().__init__()
        if dim % num_heads:
            raise ValueError(f"JointSelfAttention: dim {dim} is not divisible by num_heads {num_heads}")
        self.num_heads = num_heads
        self.attn_drop = attn_drop
        self.qkv = nn.Linear(dim, 3 * dim, bias=qkv_bias)
        self.proj = nn.Linear(dim, dim)
        self.proj_drop = Dropout(proj_drop)

    def forward(self, x: Tensor) -> Tensor:
        j, b, c = x.shape
        qkv = self.qkv(x).view(j, b, 3, self.num_heads, c // self.num_heads)
        q, k, v = qkv.permute(2, 1, 3, 0, 4).unbind(0)  # each (B, H, J, d)
        if q.dtype == torch.bfloat16 and not self.training:
            out = bf16_attention(q, k, v)  # (B, H, J, d)
        else:
            out = F.scaled_dot_product_attention(q, k, v, dropout_p=self.attn_drop if self.training else 0.0)
        out = out.permute(2, 0, 1, 3).reshape(j, b, c)  # (J, B, C)
        return self.proj_drop(self.proj(out))


def bf16_attention(q: Tensor, k: Tensor, v: Tensor) -> Tensor:
    """``softmax(q k^T / sqrt(d)) v`` with bf16 products and the softmax in fp32, for (B, H, J, d) inputs.

    At J = 17 joints the CPU flash-attention kernel spends more time tiling than computing (docs/benchmarks.md,
    bf16 profile); two small batched GEMMs and a fused softmax are faster, and the fp32 softmax is more exact.
    """
    scores = (q @ k.transpose(-1, -2)).float() * (q.shape[-1] ** -0.5)  # (B, H, J, J)
    return scores.softmax(dim=-1).to(v.dtype) @ v  # (B, H, J, d)


def modulate(x: Tensor, shift: Tensor, scale: Tensor) -> Tensor:
    """DiT adaLN modulation ``x * (1 + scale) + shift``."""
    return torch.addcmul(shift, x, scale + 1.0)


def gated_residual(x: Tensor, gate: Tensor, branch: Tensor) -> Tensor:
    """DiT gated residual ``x + gate * branch``."""
    return torch.addcmul(x, gate, branch)


def sinusoidal_embedding(t: Tensor, dim: int) -> Tensor:
    """Transformer timestep embedding ``[sin(t w), cos(t w)]``, ``w_i = 10000^(-i / (dim/2 - 1))``: (B, dim)."""
    half = dim // 2
    freqs = torch.exp(torch.arange(half, device=t.device, dtype=torch.float32) * (-math.log(10000.0) / (half - 1)))
    angles = t.to(torch.float32).unsqueeze(-1) * freqs  # (B, dim/2)
    return torch.cat([angles.sin(), angles.cos()], dim=-1)


def check_pose_2d(x: Tensor, where: str) -> None:
    """Raise a clear error unless ``x`` is a (B, 17, 2) batch of 2D poses."""
    if x.dim() != 3 or tuple(x.shape[1:]) != (NUM_JOINTS, 2):
        raise ValueError(f"{where}.forward: x expected shape (B, {NUM_JOINTS}, 2), got {tuple(x.shape)}")


def zero_root(pose: Tensor) -> Tensor:
    """The pose (B, 17, C) with joint 0 replaced by exact zeros."""
    return F.pad(pose[:, 1:], (0, 0, 1, 0))


# Rows per slice on accelerators, where large batches pay off (its peak memory: docs/benchmarks.md).
ACCELERATOR_CHUNK = 32768


def run_in_chunks(
    module: nn.Module, fn: Callable[..., Tensor], chunk: int, *rows: Tensor,
    grouped: tuple[Tensor, ...] = (), group: int = 1, pad: bool = False,
) -> Tensor:
    """``fn(*rows, *grouped)``, in slices of rows when ``module`` is in eval mode without gradients.

    Rows are independent then, so the result is the same. ``grouped`` tensors hold one entry per
    ``group`` consecutive rows; slices keep whole groups. On CPU, slices of ``chunk`` rows stay in cache
    (faster than one big batch); elsewhere slices are at least ``ACCELERATOR_CHUNK`` rows. Either way the
    activations of one slice bound the memory, whatever the batch (figures: docs/benchmarks.md).
    ``pad``: every slice has exactly the slice size (a short one is padded by repeating its last group, and
    the padding's output dropped), so that a shape-specialised compiled ``fn`` sees one shape only.
    """
    n = rows[0].shape[0]
    step = chunk if rows[0].device.type == "cpu" else max(chunk, ACCELERATOR_CHUNK)
    step = max(1, step // group) * group
    if module.training or torch.is_grad_enabled() or (n <= step and not pad):
        return fn(*rows, *grouped)
    outs = []
    for i in range(0, n, step):
        part = [r[i:i + step] for r in rows] + [g[i // group:(i + step) // group] for g in grouped]
        short = step - len(part[0])
        if pad and short:
            part = [torch.cat([p, p[-1:].expand(short // (group if k >= len(rows) else 1), *p.shape[1:])])
                    for k, p in enumerate(part)]
        outs.append(fn(*part)[:step - short])
    return torch.cat(outs)


def check_chunk(chunk: int, where: str) -> int:
    """Validate an ``inference_chunk`` argument."""
    if int(chunk) < 1:
        raise ValueError(f"{where}: inference_chunk must be >= 1, got {chunk}")
    return int(chunk)


class ResidualSelfAttention(nn.Module):
    """``x + DropPath(MHSA(LN(x)))`` on (J, B, C): DC-GCT's global module and HTNet's body level."""

    def __init__(self, dim: int, num_heads: int, drop_path: float, proj_drop: float) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(dim)
        self.attn = JointSelfAttention(dim, num_heads, qkv_bias=True, proj_drop=proj_drop)
        self.drop_path = DropPath(drop_path)

    def forward(self, x: Tensor) -> Tensor:
        return x + self.drop_path(self.attn(self.norm(x)))
