"""What the tests check the library against and the library itself does not need: inverse camera transforms,
bone lengths, the noise of all H hypotheses of a sample at once, reading a VideoPose3D file pair in one
call, and a grid of pose figures."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from matplotlib.figure import Figure

from drpose.data.dataset import PoseArrays
from drpose.data.videopose import videopose_arrays
from drpose.data.videopose_files import load_videopose_files
from drpose.diffusion.noise import _check_ids, row_noise
from drpose.geometry.cameras import Camera, _qrot
from drpose.geometry.skeleton import BONES
from drpose.vis import poses as vis


def camera_to_world(x: np.ndarray, orientation, translation) -> np.ndarray:
    """Inverse of :func:`drpose.geometry.cameras.world_to_camera`: ``X = q * X_cam + t``."""
    q = np.broadcast_to(np.asarray(orientation, dtype=x.dtype), x.shape[:-1] + (4,))
    return _qrot(q, x) + np.asarray(translation, dtype=x.dtype)


def bone_lengths(pose: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
    """Length of each of the 16 bones: (..., 17, 3) -> (..., 16)."""
    child = [c for c, _ in BONES]
    parent = [p for _, p in BONES]
    diff = pose[..., child, :] - pose[..., parent, :]
    if isinstance(diff, torch.Tensor):
        return torch.linalg.norm(diff, dim=-1)
    return np.linalg.norm(diff, axis=-1)


def hypothesis_noise(
    seed: int,
    sample_ids: torch.Tensor,
    H: int,
    step: int,
    shape: Sequence[int] = (17, 3),
    device: torch.device | str | None = None,
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """Noise of hypotheses 0..H-1 of each sample at one step (:func:`row_noise` per row): (B,) -> (B, H, *shape)."""
    _check_ids("hypothesis_noise: sample_ids", sample_ids)
    if not isinstance(H, int) or H < 1:
        raise ValueError(f"hypothesis_noise: H must be an int >= 1, got {H!r}")
    ids = sample_ids.to(device) if device is not None else sample_ids
    B = ids.shape[0]
    rows_sample = ids.repeat_interleave(H)  # (B*H,)
    rows_hyp = torch.arange(H, dtype=torch.int64, device=ids.device).repeat(B)  # (B*H,)
    return row_noise(seed, rows_sample, rows_hyp, step, shape, dtype).view(B, H, *shape)


def read_videopose(
    file_3d: str | Path,
    file_2d: str | Path,
    cameras: Mapping[str, Sequence[Camera]] | str | Path,
    *,
    subjects: Sequence[str],
    units_to_m: float,
    actions: Sequence[str] | None = None,
    camera_ids: Sequence[int | str] | None = None,
    stride: int = 1,
    skip: Iterable[tuple[str, str]] = (),
) -> PoseArrays:
    """Read the rows of ``subjects`` from a VideoPose3D 3D/2D file pair. See :func:`drpose.data.videopose.videopose_arrays`."""
    return videopose_arrays(
        load_videopose_files(file_3d, file_2d), cameras, subjects=subjects, units_to_m=units_to_m,
        actions=actions, camera_ids=camera_ids, stride=stride, skip=skip,
    )


def plot_pose_grid(samples: list[dict[str, Any]], path: str | Path) -> Figure:
    """A few fixed samples, one row each (keys of :data:`drpose.vis.SAMPLE_KEYS`; ``initial`` required)."""
    if not samples:
        raise ValueError("plot_pose_grid: no samples given")
    rows = [vis._panels(vis._sample_arrays(s, f"plot_pose_grid: sample {i}")) for i, s in enumerate(samples)]
    kinds = [[kind for kind, *_ in row] for row in rows]
    for i, row_kinds in enumerate(kinds):
        if row_kinds != kinds[0]:
            raise ValueError(f"plot_pose_grid: sample {i} has panels {row_kinds} but sample 0 has {kinds[0]}; "
                             f"give every sample the same pose kinds")
    fig = vis._new_figure(len(rows), len(rows[0]))
    for r, (sample, panels) in enumerate(zip(samples, rows)):
        axes = vis._draw_row(fig, r, len(rows), panels)
        if sample.get("title"):
            axes[0].set_title(f"{sample['title']}\n{axes[0].get_title()}", fontsize=9)
    vis.save_figure(fig, path)
    return fig


def exit_code(main, argv: list[str]) -> int:
    """The exit code of an argparse command's ``main(argv)``: what it returns, or the code of its SystemExit
    (a user mistake exits 2 through the commands' one error path, drpose.cli.user_errors)."""
    try:
        return int(main(argv) or 0)
    except SystemExit as exit_:
        return int(exit_.code or 0)
