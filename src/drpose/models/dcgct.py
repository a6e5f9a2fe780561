"""DC-GCT initial predictor: dual-chain local graph / global attention blocks (2,069,827 params;
docs/method.md#initial-predictors).

``forward(x (B, 17, 2)) -> (B, 17, 3)`` root-relative metres, root exactly zero. Hidden state is
joint-major (J, B, C) so the ST-GCN partitions act as plain GEMMs (see graph.py).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from drpose.models.dropout import Dropout
from drpose.models.graph import graph_conv, stgcn_partitions
from drpose.models.layers import DropPath, FeedForward, JointBatchNorm, ResidualSelfAttention
from drpose.models.lifter import JointLifter
from drpose.models.registry import register_predictor


class PartitionGraphConv(nn.Module):
    """ST-GCN spatial graph conv: a 1x1 conv to K partitions of ``out`` channels, summed through them."""

    def __init__(self, in_dim: int, out_dim: int) -> None:
        super().__init__()
        partitions = stgcn_partitions().to(torch.float32)  # (K, J, J), receiver x sender
        k = partitions.shape[0]
        self.register_buffer("partitions", partitions, persistent=False)
        # Per-partition conv bias b_k reaches joint i as sum_k rowsum(P_k)[i] b_k.
        self.register_buffer("bias_mix", partitions.sum(-1).T.contiguous(), persistent=False)  # (J, K)
        bound = 1.0 / math.sqrt(in_dim)  # PyTorch's default Conv2d(in, K*out, 1) initialisation
        self.weight = nn.Parameter(torch.empty(k, in_dim, out_dim).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(k, out_dim).uniform_(-bound, bound))

    def forward(self, x: Tensor) -> Tensor:  # (J, B, Cin) -> (J, B, Cout)
        return graph_conv(x, self.partitions, self.weight).add_((self.bias_mix @ self.bias).unsqueeze(1))


class GraphConvUnit(nn.Module):
    """``GELU(Drop(BN(1x1(Drop(ReLU(BN(G(x))))))))`` with G the partition graph conv."""

    def __init__(self, in_dim: int, out_dim: int, dropout: float) -> None:
        super().__init__()
        self.gcn = PartitionGraphConv(in_dim, out_dim)
        self.bn1 = JointBatchNorm(out_dim)
        self.pointwise = nn.Linear(out_dim, out_dim)
        self.bn2 = JointBatchNorm(out_dim)
        self.drop = Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        h = self.drop(F.relu(self.bn1(self.gcn(x))))
        return F.gelu(self.drop(self.bn2(self.pointwise(h))))


class LocalModule(nn.Module):
    """``x + DropPath(LN(G(2d->d)(G(d->2d)(LN(x)))))``."""

    def __init__(self, dim: int, drop_path: float, gcn_dropout: float) -> None:
        super().__init__()
        self.norm_in = nn.LayerNorm(dim)
        self.gcn1 = GraphConvUnit(dim, 2 * dim, gcn_dropout)
        self.gcn2 = GraphConvUnit(2 * dim, dim, gcn_dropout)
        self.norm_out = nn.LayerNorm(dim)
        self.drop_path = DropPath(drop_path)

    def forward(self, x: Tensor) -> Tensor:
        return x + self.drop_path(self.norm_out(self.gcn2(self.gcn1(self.norm_in(x)))))


class DualChainBlock(nn.Module):
    """Chain 1 (local -> global) and chain 2 (global -> local) exchanging through a fusion MLP."""

    def __init__(self, dim: int, local_dim: int, num_heads: int, drop_path: float, dropout: float,
                 gcn_dropout: float) -> None:
        super().__init__()
        self.split = (local_dim, dim - local_dim)
        self.local1 = LocalModule(local_dim, drop_path, gcn_dropout)
        self.global1 = ResidualSelfAttention(local_dim, num_heads, drop_path, dropout)
        self.global2 = ResidualSelfAttention(dim - local_dim, num_heads, drop_path, dropout)
        self.local2 = LocalModule(dim - local_dim, drop_path, gcn_dropout)
        self.norm_fusion = nn.LayerNorm(dim, eps=1e-6)
        self.fusion = FeedForward(dim, dim - local_dim, drop=dropout)
        self.norm_mlp = nn.LayerNorm(dim, eps=1e-6)
        self.mlp = FeedForward(dim, 4 * dim, drop=dropout)
        self.drop_path = DropPath(drop_path)

    def forward(self, x: Tensor) -> Tensor:  # (J, B, C)
        x1, x2 = x.split(self.split, dim=-1)  # channels 32 | 128
        f = torch.cat([self.local1(x1), self.global2(x2)], dim=-1)  # first module of each chain
        f1, f2 = (f + self.fusion(self.norm_fusion(f))).split(self.split, dim=-1)  # f' = f + MLP(LN(f))
        y1, y2 = f.split(self.split, dim=-1)
        x = torch.cat([self.global1(y1 + f1), self.local2(y2 + f2)], dim=-1) + f  # second modules, + f
        return x + self.drop_path(self.mlp(self.norm_mlp(x)))


@register_predictor("dcgct")
class DCGCT(JointLifter):
    """DC-GCT: Linear(2->dim) + position embedding -> dual-chain blocks -> LayerNorm -> Linear(dim->3)."""

    def __init__(
        self,
        dim: int = 160,
        depth: int = 3,
        num_heads: int = 8,
        local_dim: int = 32,
        dropout: float = 0.1,
        gcn_dropout: float = 0.05,
        drop_path: tuple[float, float] = (0.1, 0.3),
        inference_chunk: int = 256,
    ) -> None:
        if not 0 < local_dim < dim:
            raise ValueError(f"DCGCT: local_dim must be in (0, dim={dim}), got {local_dim}")
        super().__init__(
            "DCGCT", dim, depth, drop_path, inference_chunk,
            lambda rate: DualChainBlock(dim, local_dim, num_heads, rate, dropout, gcn_dropout),
        )
