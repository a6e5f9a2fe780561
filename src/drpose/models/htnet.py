"""HTNet initial predictor: joint-, part- and body-level streams per block (3,048,489 params;
docs/method.md#initial-predictors).

``forward(x (B, 17, 2)) -> (B, 17, 3)`` root-relative metres, root exactly zero. Hidden state is
joint-major (J, B, C).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from drpose.models.graph import htnet_adjacency
from drpose.models.layers import DropPath, FeedForward, ResidualSelfAttention
from drpose.models.lifter import JointLifter
from drpose.models.registry import register_predictor

# Limbs as (hip or shoulder, knee or elbow, foot or wrist): right leg, left leg, left arm, right arm.
LIMBS = ((1, 2, 3), (4, 5, 6), (11, 12, 13), (14, 15, 16))


class ModulatedGraphConv(nn.Module):
    """``diag(A) (M * X W0) + offdiag(A) (M * X W1) + b`` with A = sym(A_fixed + A_learned) (Zou & Tang)."""

    def __init__(self, in_dim: int, out_dim: int) -> None:
        super().__init__()
        adj = htnet_adjacency().to(torch.float32)
        self.register_buffer("adj_fixed", adj, persistent=False)
        self.register_buffer("off_diag", 1.0 - torch.eye(adj.shape[0]), persistent=False)
        self.weight = nn.Parameter(torch.empty(2, in_dim, out_dim))  # W0 (self), W1 (neighbours)
        self.modulation = nn.Parameter(torch.empty(adj.shape[0], out_dim))  # M, per joint and channel
        self.adj_offset = nn.Parameter(torch.full_like(adj, 1e-6))
        self.bias = nn.Parameter(torch.empty(out_dim).uniform_(-1 / math.sqrt(out_dim), 1 / math.sqrt(out_dim)))
        nn.init.xavier_uniform_(self.weight, gain=1.414)
        nn.init.xavier_uniform_(self.modulation, gain=1.414)

    def forward(self, x: Tensor) -> Tensor:  # (J, B, Cin) -> (J, B, Cout)
        j, b, cin = x.shape
        cout = self.weight.shape[-1]
        adj = self.adj_fixed + self.adj_offset
        adj = (adj + adj.T) / 2
        h = (x.reshape(j * b, cin) @ self.weight.permute(1, 0, 2).reshape(cin, 2 * cout)).view(j, b, 2, cout)
        self_term = h[:, :, 0] * (torch.diagonal(adj).unsqueeze(1) * self.modulation).unsqueeze(1)  # (J, B, Cout)
        neighbours = h[:, :, 1] * self.modulation.unsqueeze(1)
        out = torch.addmm(self_term.view(j, b * cout), adj * self.off_diag, neighbours.view(j, b * cout))
        return out.view(j, b, cout).add_(self.bias)


class JointLevel(nn.Module):
    """LJC: ``x + DropPath(LN(MGC(h->d)(GELU(MGC(d->h)(LN(x))))))``."""

    def __init__(self, dim: int, hidden: int, drop_path: float) -> None:
        super().__init__()
        self.norm_in = nn.LayerNorm(dim)
        self.gcn1 = ModulatedGraphConv(dim, hidden)
        self.gcn2 = ModulatedGraphConv(hidden, dim)
        self.norm_out = nn.LayerNorm(dim)
        self.drop_path = DropPath(drop_path)

    def forward(self, x: Tensor) -> Tensor:
        return x + self.drop_path(self.norm_out(self.gcn2(F.gelu(self.gcn1(self.norm_in(x))))))


class LimbPooling(nn.Module):
    """One IPC branch: a strided Conv1d over each limb's ``span`` end joints, refined by an MLP, written
    back onto the limb's distal ``span - 1`` joints of the normalised input."""

    def __init__(self, dim: int, hidden: int, span: int, drop: float, drop_path: float) -> None:
        super().__init__()
        limbs = torch.tensor([limb[-span:] for limb in LIMBS])  # (4, span)
        self.register_buffer("gather", limbs.flatten(), persistent=False)
        self.register_buffer("distal", limbs[:, 1:].flatten(), persistent=False)  # joints overwritten
        self.register_buffer("source", torch.arange(len(LIMBS)).repeat_interleave(span - 1), persistent=False)
        self.span = span
        self.norm = nn.LayerNorm(dim)
        self.conv = nn.Linear(span * dim, dim)  # Conv1d(dim, dim, kernel=span, stride=span), same init
        self.norm_mlp = nn.LayerNorm(dim)
        self.mlp = FeedForward(dim, hidden, drop=drop)
        self.drop_path = DropPath(drop_path)

    def forward(self, x: Tensor) -> Tensor:  # (J, B, C) -> (J, B, C)
        n = self.norm(x)
        _, b, c = n.shape
        limbs = n.index_select(0, self.gather).view(len(LIMBS), self.span, b, c)
        limbs = limbs.permute(0, 2, 1, 3).reshape(len(LIMBS), b, self.span * c)  # (4, B, span*C)
        p = self.drop_path(F.gelu(self.conv(limbs)))  # (4, B, C)
        p = p + self.drop_path(self.mlp(self.norm_mlp(p)))
        # Each limb feeds its own distal joints (the public code swaps the arms in its 3-joint branch).
        return n.index_copy(0, self.distal, p.index_select(0, self.source))


class PartLevel(nn.Module):
    """IPC: ``x + LimbPool3(x) + LimbPool2(x)`` over the 3-joint limbs and their 2 end joints."""

    def __init__(self, dim: int, hidden: int, drop: float, drop_path: float) -> None:
        super().__init__()
        self.limb3 = LimbPooling(dim, hidden, 3, drop, drop_path)
        self.limb2 = LimbPooling(dim, hidden, 2, drop, drop_path)

    def forward(self, x: Tensor) -> Tensor:
        return self.limb3(x) + self.limb2(x) + x


class HierarchicalBlock(nn.Module):
    """Three streams in sequence, each adding the previous stream's output to its own input, then an MLP."""

    def __init__(self, dim: int, num_heads: int, gcn_hidden: int, mlp_hidden: int, drop_path: float,
                 dropout: float) -> None:
        super().__init__()
        if dim % 3:
            raise ValueError(f"HTNet: dim must be divisible by 3 (three streams), got {dim}")
        d = dim // 3
        self.joint = JointLevel(d, gcn_hidden, drop_path)
        self.part = PartLevel(d, mlp_hidden, dropout, drop_path)
        self.body = ResidualSelfAttention(d, num_heads, drop_path, dropout)
        self.norm_mlp = nn.LayerNorm(dim, eps=1e-6)
        self.mlp = FeedForward(dim, mlp_hidden, drop=dropout)
        self.drop_path = DropPath(drop_path)

    def forward(self, x: Tensor) -> Tensor:  # (J, B, C)
        x_joint, x_part, x_body = x.chunk(3, dim=-1)
        x_joint = self.joint(x_joint)
        x_part = self.part(x_part + x_joint)  # each stream adds the previous stream's output
        x_body = self.body(x_body + x_part)
        h = torch.cat([x_joint, x_part, x_body], dim=-1)
        return h + self.drop_path(self.mlp(self.norm_mlp(h)))


@register_predictor("htnet")
class HTNet(JointLifter):
    """HTNet: Linear(2->dim) + position embedding -> hierarchical blocks -> LayerNorm -> Linear(dim->3)."""

    def __init__(
        self,
        dim: int = 240,
        depth: int = 3,
        num_heads: int = 8,
        gcn_hidden: int = 384,
        mlp_hidden: int = 1024,
        dropout: float = 0.1,
        drop_path: tuple[float, float] = (0.1, 0.3),
        inference_chunk: int = 256,
    ) -> None:
        super().__init__(
            "HTNet", dim, depth, drop_path, inference_chunk,
            lambda rate: HierarchicalBlock(dim, num_heads, gcn_hidden, mlp_hidden, rate, dropout),
        )
