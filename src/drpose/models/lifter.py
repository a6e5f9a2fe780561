"""The shell both transformer lifters share: per-joint embedding + position embedding -> blocks ->
LayerNorm -> Linear(dim->3) (docs/method.md#initial-predictors), run in row slices at inference."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor, nn

from drpose.geometry.skeleton import NUM_JOINTS
from drpose.models.layers import check_chunk, check_pose_2d, run_in_chunks, zero_root


class JointLifter(nn.Module):
    """(B, 17, 2) normalised 2D -> (B, 17, 3) root-relative metres; ``make_block(drop_path_rate)`` builds
    each of the ``depth`` blocks, which map (J, B, dim) to (J, B, dim)."""

    def __init__(self, name: str, dim: int, depth: int, drop_path: tuple[float, float], inference_chunk: int,
                 make_block: Callable[[float], nn.Module]) -> None:
        super().__init__()
        if len(drop_path) != 2:
            raise ValueError(f"{name}: drop_path must be (first, last) block rates, got {drop_path!r}")
        self.name = name
        self.inference_chunk = check_chunk(inference_chunk, name)
        self.embed = nn.Linear(2, dim)
        self.pos_embed = nn.Parameter(torch.zeros(NUM_JOINTS, 1, dim))
        rates = torch.linspace(drop_path[0], drop_path[1], depth).tolist()  # DropPath rates over the blocks
        self.blocks = nn.ModuleList(make_block(rate) for rate in rates)
        self.norm = nn.LayerNorm(dim, eps=1e-6)
        self.head = nn.Linear(dim, 3)

    def forward(self, x: Tensor) -> Tensor:
        """(B, 17, 2) normalised 2D -> (B, 17, 3) root-relative metres, joint 0 = 0."""
        check_pose_2d(x, self.name)
        return run_in_chunks(self, self._lift, self.inference_chunk, x)

    def _lift(self, x: Tensor) -> Tensor:
        h = self.embed(x.transpose(0, 1)) + self.pos_embed  # (J, B, C)
        for block in self.blocks:
            h = block(h)
        return zero_root(self.head(self.norm(h)).transpose(0, 1))  # (B, J, 3)
