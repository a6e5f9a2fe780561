"""Overlay files of a prediction on images or a video: a PNG per image, an MP4 for a video.

The frames are decoded again by the detector environment (:func:`drpose.inference.detector.read_frames`,
the same OpenCV decoding the detector saw) and drawn by :class:`drpose.vis.overlay.Overlay`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from drpose.inference.detector import VideoWriter, read_frames
from drpose.vis.overlay import Overlay


def frame_note(out: dict[str, np.ndarray], i: int) -> str:
    """What the image panel says about frame ``i``: nothing when it is a good estimate."""
    if not out["detected"][i]:
        return "no person found (pose interpolated, valid=False)"
    if out["damaged"][i]:
        return "decoded only in part: a truncated file (valid=False)"
    return "" if out["valid"][i] else "too many low-score joints (valid=False)"


def draw_frame(fig: Overlay, image: np.ndarray, out: dict[str, np.ndarray], i: int, title: str) -> None:
    """Frame ``i``; ``image`` may be reduced (a large photo), the keypoints are scaled to it from full resolution."""
    scale = np.array(image.shape[1::-1]) / out["image_size"][i]  # (2,) x, y
    kp = out["keypoints_2d"][i] * scale if out["detected"][i] else None
    fig.draw(image, kp, out["pose_3d"][i] / 1000.0, out["hypotheses"][i] / 1000.0, title=title,
             note=frame_note(out, i))


def write_overlay(out: dict[str, np.ndarray], cfg: Any, npz_path: Path) -> Path:
    """``<output>_overlay.png`` (one image), ``<output>_overlay/<name>.png`` (a folder), ``<output>_overlay.mp4``."""
    from tqdm import tqdm

    n = len(out["pose_3d"])
    frames = read_frames(cfg.input, python=cfg.detector.python)
    is_video = str(out["input_kind"]) == "video"
    fps = float(out["fps"]) if np.isfinite(out["fps"]) else float(cfg.fps)  # a video may not say its rate
    stem = npz_path.with_name(npz_path.stem + "_overlay")
    bar = tqdm(total=n, desc="overlay", unit="frame", disable=not cfg.progress or n == 1)
    fig: Overlay | None = None
    fig_size: tuple[int, int] | None = None
    writer: VideoWriter | None = None
    drawn = 0
    try:
        for i, image in enumerate(frames):
            h, w = image.shape[:2]
            if fig is None or (w, h) != fig_size:
                fig, fig_size = Overlay(w, h), (w, h)
            if is_video:
                t = i / fps
                draw_frame(fig, image, out, i, title=f"frame {i}  ({t:.2f} s)")
                rgb = fig.render()
                if writer is None:
                    writer = VideoWriter(stem.with_suffix(".mp4"), rgb.shape[1], rgb.shape[0], fps,
                                         python=cfg.detector.python)
                writer.write(rgb)
            else:
                draw_frame(fig, image, out, i, title=str(out["frame_ids"][i]))
                target = stem.with_suffix(".png") if n == 1 else stem / (Path(str(out["frame_ids"][i])).stem + ".png")
                fig.save(target)
            drawn += 1
            bar.update(1)
    finally:
        bar.close()
        if writer is not None:
            writer.close()
    if drawn != n:
        raise RuntimeError(f"overlay: the frame reader gave {drawn} frames, the detector {n}")
    return stem.with_suffix(".mp4") if is_video else stem.with_suffix(".png") if n == 1 else stem
