"""Windows of consecutive frames: each sample's 2D of the T frames around it (or ending at it), from its own
(clip, camera) at the file's frame rate, padded at clip ends by repeating the edge frame (VideoPose3D).

A split keeps every frame of each (clip, camera) once, in :attr:`FrameWindows.frames_2d` (M, 17, 2), and
each sample the indices of its window's frames in it (:attr:`FrameWindows.rows` (N, T)): ``data.stride``
and ``data.limit`` thin out the samples (the centre frames) only, never the frames inside a window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from drpose.data.validation import PoseDataError


def check_window(window: int, causal: bool) -> tuple[int, bool]:
    """``data.window`` (a positive odd integer) and ``data.causal`` (a bool), or a PoseDataError."""
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1 or window % 2 == 0:
        raise PoseDataError(f"data.window: expected a positive odd number of frames (1, 3, ..., 27, 81), "
                            f"found {window!r}")
    if not isinstance(causal, (bool, np.bool_)):
        raise PoseDataError(f"data.causal: expected true or false, found {causal!r}")
    return int(window), bool(causal)


def window_offsets(window: int, causal: bool) -> np.ndarray:
    """Frame offsets of a window from its sample's frame: -(T-1)..0 (causal) or -(T//2)..T//2: (T,)."""
    window, causal = check_window(window, causal)
    return np.arange(-(window - 1), 1) if causal else np.arange(-(window // 2), window // 2 + 1)


def sequence_windows(length: int, frames: np.ndarray, window: int, causal: bool) -> np.ndarray:
    """Frame indices in a sequence of ``length`` frames of the windows of ``frames`` (n,), the edge frame
    repeated where a window runs past either end: (n, T)."""
    idx = np.asarray(frames, dtype=np.int64)[:, None] + window_offsets(window, causal)  # (n, T)
    return np.clip(idx, 0, length - 1)


def run_windows(runs: np.ndarray, window: int, causal: bool) -> np.ndarray:
    """Windows (N, T) into one sequence of N frames split into runs (``runs`` (N,): one id per frame, a new
    run wherever it changes): each frame's window stays inside its own run, whose edge frames are repeated
    as a clip's are (:func:`sequence_windows`); a causal window needs only its run's start, never its end."""
    runs = np.asarray(runs)
    if runs.ndim != 1:
        raise ValueError(f"run_windows: expected one run id per frame (N,), got shape {runs.shape}")
    starts = np.flatnonzero(np.r_[True, runs[1:] != runs[:-1]]) if len(runs) else np.zeros(0, np.int64)
    ends = np.r_[starts[1:], len(runs)]
    parts = [a + sequence_windows(b - a, np.arange(b - a), window, causal) for a, b in zip(starts, ends)]
    return np.concatenate(parts) if parts else np.zeros((0, check_window(window, causal)[0]), np.int64)  # (N, T)


@dataclass(frozen=True)
class FrameWindows:
    """Every frame of a split's sequences (M, 17, 2) and each sample's window into them (N, T)."""

    frames_2d: np.ndarray  # (M, 17, 2) normalised 2D, every frame of every (clip, camera)
    rows: np.ndarray  # (N, T) int64 indices into frames_2d
    causal: bool

    def __post_init__(self) -> None:
        if self.rows.ndim != 2 or self.frames_2d.ndim != 3:
            raise ValueError(f"FrameWindows: expected frames_2d (M, J, 2) and rows (N, T), got "
                             f"{self.frames_2d.shape} and {self.rows.shape}")
        if self.rows.size and (self.rows.min() < 0 or self.rows.max() >= len(self.frames_2d)):
            raise ValueError("FrameWindows: a window row points outside frames_2d")

    @property
    def size(self) -> int:
        """T, the frames per window."""
        return self.rows.shape[1]

    @property
    def own(self) -> int:
        """Where in the window the sample's own frame is: the centre, or the last frame (causal)."""
        return self.size - 1 if self.causal else self.size // 2

    def subset(self, rows: np.ndarray) -> "FrameWindows":
        """The windows of the samples ``rows`` (index array or boolean mask); the frames stay whole."""
        return FrameWindows(self.frames_2d, self.rows[rows], self.causal)


def concatenate_windows(parts: list[tuple[np.ndarray, np.ndarray]], causal: bool) -> FrameWindows:
    """One :class:`FrameWindows` from (frames (M_i, 17, 2), windows (N_i, T) local to them) per sequence."""
    offsets = np.cumsum([0] + [len(f) for f, _ in parts[:-1]])
    return FrameWindows(
        frames_2d=np.concatenate([f for f, _ in parts]).astype(np.float32),
        rows=np.concatenate([w + o for (_, w), o in zip(parts, offsets)]).astype(np.int64),
        causal=causal,
    )


class WindowView:
    """Windows of many rows, gathered a slice at a time: ``len()`` and ``view[a:b]`` -> (b - a, T, 17, 2)."""

    def __init__(self, frames_2d: torch.Tensor, rows: torch.Tensor) -> None:
        self.frames_2d, self.rows = frames_2d, rows  # (M, 17, 2), (N, T)

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, rows: slice) -> torch.Tensor:
        return self.frames_2d[self.rows[rows]]  # (b, T, 17, 2)
