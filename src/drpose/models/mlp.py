"""Residual MLP baseline of Martinez et al. (ICCV 2017), ~4.3M parameters: a fast initial predictor.

``forward(x (B, 17, 2)) -> (B, 17, 3)``: the network predicts the 16 non-root joints, the root is zero.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn

from drpose.geometry.skeleton import NUM_JOINTS
from drpose.models.dropout import Dropout
from drpose.models.layers import check_chunk, check_pose_2d, run_in_chunks
from drpose.models.registry import register_predictor


def _dense(in_dim: int, out_dim: int, dropout: float) -> nn.Sequential:
    """``Linear -> BatchNorm -> ReLU -> Dropout``."""
    return nn.Sequential(nn.Linear(in_dim, out_dim), nn.BatchNorm1d(out_dim), nn.ReLU(), Dropout(dropout))


class ResidualStage(nn.Module):
    """``x + dense(dense(x))``."""

    def __init__(self, dim: int, dropout: float) -> None:
        super().__init__()
        self.layers = nn.Sequential(_dense(dim, dim, dropout), _dense(dim, dim, dropout))

    def forward(self, x: Tensor) -> Tensor:
        return x + self.layers(x)


@register_predictor("mlp")
class MartinezMLP(nn.Module):
    """Linear(34->hidden)+BN+ReLU+Dropout -> residual stages -> Linear(hidden->48), root fixed at zero."""

    def __init__(
        self, hidden: int = 1024, stages: int = 2, dropout: float = 0.5, inference_chunk: int = 4096
    ) -> None:
        super().__init__()
        self.inference_chunk = check_chunk(inference_chunk, "MartinezMLP")
        self.inp = _dense(NUM_JOINTS * 2, hidden, dropout)
        self.stages = nn.Sequential(*(ResidualStage(hidden, dropout) for _ in range(stages)))
        self.out = nn.Linear(hidden, (NUM_JOINTS - 1) * 3)

    def forward(self, x: Tensor) -> Tensor:
        """(B, 17, 2) normalised 2D -> (B, 17, 3) root-relative metres, joint 0 = 0."""
        check_pose_2d(x, "MartinezMLP")
        return run_in_chunks(self, self._lift, self.inference_chunk, x)

    def _lift(self, x: Tensor) -> Tensor:
        b = x.shape[0]
        pose = self.out(self.stages(self.inp(x.reshape(b, -1)))).view(b, NUM_JOINTS - 1, 3)  # (B, 16, 3)
        return F.pad(pose, (0, 0, 1, 0))  # (B, 17, 3), zero root row
