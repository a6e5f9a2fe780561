"""Fixed graph matrices of the 17-joint skeleton and the joint-mixing convolution
(docs/method.md#initial-predictors, docs/method.md#refiner).

Every model in :mod:`drpose.models` keeps its hidden state *joint-major*, ``(J, B, C)``: mixing joints
with a fixed ``(J', J)`` matrix is then one plain matrix product against the ``(J, B*C)`` view, with no
per-sample copy of the adjacency. Matrices here are "receiver x sender": ``out = P @ x``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from drpose.geometry.skeleton import LEFT, PARENTS, RIGHT

SPINE = 7  # centre of the ST-GCN spatial partitions (DC-GCT)


def bone_adjacency(parents: Sequence[int] = PARENTS) -> Tensor:
    """Symmetric 0/1 adjacency of the skeleton tree, no self loops: (J, J)."""
    n = len(parents)
    adj = torch.zeros(n, n, dtype=torch.float64)
    for child, parent in enumerate(parents):
        if parent >= 0:
            adj[child, parent] = adj[parent, child] = 1.0
    return adj


def row_normalize(adj: Tensor) -> Tensor:
    """``D^-1 A`` with D the row sums (rows of zeros stay zero)."""
    deg = adj.sum(-1, keepdim=True)
    return adj / torch.where(deg > 0, deg, torch.ones_like(deg))


def sym_normalize(adj: Tensor, eps: float = 1e-5) -> Tensor:
    """``D^-1/2 A D^-1/2`` with D the *column* sums plus ``eps`` (GraFormer's LAM-GConv), (..., J, J)."""
    d = (adj.sum(-2) + eps).rsqrt()  # (..., J)
    return d.unsqueeze(-1) * adj * d.unsqueeze(-2)


def chebyshev_basis(adj: Tensor, order: int = 2) -> Tensor:
    """``[T_0, ..., T_order]`` of ``L = I - D^-1 (A + I)``: T0 = I, T1 = L, Tk = 2 L T(k-1) - T(k-2).

    ``adj`` is the 0/1 adjacency without self loops; returns (order + 1, J, J).
    """
    if order < 0:
        raise ValueError(f"chebyshev_basis: order must be >= 0, got {order}")
    eye = torch.eye(adj.shape[-1], dtype=adj.dtype)
    lap = eye - row_normalize(adj + eye)
    terms = [eye, lap]
    for _ in range(2, order + 1):
        terms.append(2 * lap @ terms[-1] - terms[-2])
    return torch.stack(terms[: order + 1])


def distance_to(centre: int, parents: Sequence[int] = PARENTS) -> Tensor:
    """Hops from ``centre`` to every joint along the tree: (J,) int64."""
    adj = bone_adjacency(parents) > 0
    dist = torch.full((len(parents),), -1, dtype=torch.int64)
    dist[centre] = 0
    frontier = [centre]
    while frontier:
        nxt = []
        for j in frontier:
            for k in torch.nonzero(adj[j]).flatten().tolist():
                if dist[k] < 0:
                    dist[k] = dist[j] + 1
                    nxt.append(k)
        frontier = nxt
    return dist


def stgcn_partitions(
    parents: Sequence[int] = PARENTS,
    left: Sequence[int] = LEFT,
    right: Sequence[int] = RIGHT,
    centre: int = SPINE,
) -> Tensor:
    """DC-GCT's four ST-GCN spatial partitions: self, towards the centre, away, symmetric.

    The graph is self + tree edges + left/right partner edges, normalised by each receiving joint's
    degree (ST-GCN's column normalisation, written receiver x sender here), then split by the sender's
    distance to the spine relative to the receiver's. Returns (4, J, J); the four sum to a row-stochastic
    matrix.
    """
    n = len(parents)
    tree = bone_adjacency(parents)
    sym = torch.zeros(n, n, dtype=torch.float64)
    sym[list(left), list(right)] = sym[list(right), list(left)] = 1.0
    full = tree + sym + torch.eye(n, dtype=torch.float64)
    norm = row_normalize(full)
    dist = distance_to(centre, parents)
    sender_farther = dist.unsqueeze(0) > dist.unsqueeze(1)  # [receiver i, sender j]: d_j > d_i
    towards = norm * tree * sender_farther  # messages flowing towards the spine
    away = norm * tree * (~sender_farther)
    return torch.stack([torch.diag(torch.diagonal(norm)), towards, away, norm * sym])


def htnet_adjacency(parents: Sequence[int] = PARENTS) -> Tensor:
    """HTNet's fixed adjacency: bones row-normalised without self loops, then a unit diagonal: (J, J)."""
    adj = row_normalize(bone_adjacency(parents))
    return adj + torch.eye(adj.shape[0], dtype=adj.dtype)


def graph_conv(x: Tensor, basis: Tensor, weight: Tensor) -> Tensor:
    """``sum_k basis[k] @ x @ weight[k]`` for joint-major ``x`` (J, B, Cin) -> (J, B, Cout), no bias.

    ``basis`` (K, J', J), ``weight`` (K, Cin, Cout). Mixes joints first when Cin <= Cout, else projects
    first, so the one layout copy touches the narrower side; everything else is two plain GEMMs.
    """
    k, j_out, j_in = basis.shape
    _, b, cin = x.shape
    cout = weight.shape[-1]
    if cin <= cout:
        z = basis.reshape(k * j_out, j_in) @ x.reshape(j_in, b * cin)  # (K*J', B*Cin)
        z = z.view(k, j_out * b, cin).permute(1, 0, 2).reshape(j_out * b, k * cin)  # (J'*B, K*Cin)
        return (z @ weight.reshape(k * cin, cout)).view(j_out, b, cout)
    w_cat = weight.permute(1, 0, 2).reshape(cin, k * cout)
    h = (x.reshape(j_in * b, cin) @ w_cat).view(j_in, b, k, cout)  # (J, B, K, Cout)
    h = h.permute(2, 0, 1, 3).reshape(k * j_in, b * cout)  # (K*J, B*Cout)
    return (basis.permute(1, 0, 2).reshape(j_out, k * j_in) @ h).view(j_out, b, cout)


def mix_joints(x: Tensor, matrix: Tensor) -> Tensor:
    """``matrix @ x`` over the joint axis of joint-major ``x`` (J, B, C) -> (J', B, C), one GEMM."""
    j_in, b, c = x.shape
    return (matrix @ x.reshape(j_in, b * c)).view(matrix.shape[0], b, c)
