"""Temporal initial predictor: VideoPose3D's dilated temporal convolutions (Pavllo et al., CVPR 2019), in the
single-output form it trains with (``TemporalModelOptimized1f``: each dilated convolution as a strided one,
the same weights and the same output for one frame) (docs/temporal.md#temporal-predictor).

``forward(x (B, T, 17, 2)) -> (B, 17, 3)``: the pose of the window's own frame, its centre or, with
``causal``, its last frame. The receptive field is the product of ``filter_widths`` (3, 3, 3: 27 frames;
3, 3, 3, 3: 81); a longer window is cropped to the receptive field around its own frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch.nn.functional as F
from torch import Tensor, nn

from drpose.geometry.skeleton import NUM_JOINTS
from drpose.models.dropout import Dropout
from drpose.models.registry import register_predictor


def _conv_bn(in_dim: int, out_dim: int, width: int) -> nn.Sequential:
    """Conv1d(width, stride width, no bias) -> BatchNorm1d (VideoPose3D's momentum 0.1)."""
    return nn.Sequential(nn.Conv1d(in_dim, out_dim, width, stride=width, bias=False),
                         nn.BatchNorm1d(out_dim, momentum=0.1))


@register_predictor("tcn")
class TemporalConvNet(nn.Module):
    """VideoPose3D's temporal model: expand conv, residual blocks of (width-w conv, 1x1 conv), 1x1 shrink.

    Each block's residual is the frame of its input group aligned with the output frame: the centre of
    each group of ``w`` frames, or its last frame with ``causal`` (VideoPose3D's ``causal_shift``).
    """

    temporal = True  # the LightningModules feed it ``pose_2d_window`` instead of ``pose_2d``

    def __init__(self, filter_widths: Sequence[int] = (3, 3, 3), channels: int = 1024, dropout: float = 0.25,
                 causal: bool = False) -> None:
        super().__init__()
        widths = [int(w) for w in filter_widths]
        if not widths or any(w < 1 or w % 2 == 0 for w in widths):
            raise ValueError(f"TemporalConvNet: filter_widths must be odd and positive, got {list(filter_widths)}")
        self.filter_widths, self.causal = widths, bool(causal)
        self.receptive_field = math.prod(widths)
        self.expand = _conv_bn(NUM_JOINTS * 2, channels, widths[0])
        self.blocks = nn.ModuleList(
            nn.ModuleList([_conv_bn(channels, channels, w), _conv_bn(channels, channels, 1)]) for w in widths[1:]
        )
        self.drop = Dropout(dropout)
        self.shrink = nn.Conv1d(channels, (NUM_JOINTS - 1) * 3, 1)

    @property
    def own_frame(self) -> int:
        """Index of the output frame in the receptive field: its centre, or its last frame (causal)."""
        return self.receptive_field - 1 if self.causal else self.receptive_field // 2

    def crop(self, x: Tensor) -> Tensor:
        """The receptive field's frames of a window (B, T, 17, 2) around its own frame: (B, RF, 17, 2)."""
        if x.dim() != 4 or tuple(x.shape[2:]) != (NUM_JOINTS, 2):
            raise ValueError(f"TemporalConvNet.forward: x expected shape (B, T, {NUM_JOINTS}, 2), got {tuple(x.shape)}")
        t, rf = x.shape[1], self.receptive_field
        if t < rf or t % 2 == 0:
            raise ValueError(f"TemporalConvNet: a window of {t} frames for a receptive field of {rf}: set "
                             f"data.window={rf} (odd, >= the product of predictor.filter_widths)")
        own = t - 1 if self.causal else t // 2  # the window's own frame
        start = own - self.own_frame
        return x[:, start : start + rf]

    def forward(self, x: Tensor) -> Tensor:
        """(B, T, 17, 2) normalised 2D window -> (B, 17, 3) root-relative metres of its own frame, joint 0 = 0."""
        x = self.crop(x)  # (B, RF, 17, 2)
        b = x.shape[0]
        h = x.reshape(b, self.receptive_field, NUM_JOINTS * 2).transpose(1, 2)  # (B, 34, RF)
        h = self.drop(F.relu(self.expand(h)))  # (B, C, RF / w0)
        for width, (conv, pointwise) in zip(self.filter_widths[1:], self.blocks):
            pick = width - 1 if self.causal else width // 2  # the group's frame aligned with the output
            res = h[:, :, pick::width]  # (B, C, L / w)
            h = self.drop(F.relu(conv(h)))  # (B, C, L / w)
            h = res + self.drop(F.relu(pointwise(h)))  # (B, C, L / w)
        pose = self.shrink(h).view(b, NUM_JOINTS - 1, 3)  # (B, C, 1) -> (B, 16, 3)
        return F.pad(pose, (0, 0, 1, 0))  # (B, 17, 3), zero root row
