"""Run by tests/fuzz/test_fuzz_media.py under the detector environment's Python (it has OpenCV, drpose does not).

    python media_probe.py seeds <folder>   writes the seed media, prints their description as one JSON line
    python media_probe.py serve            for each input path on stdin, one JSON line of what
                                           drpose.inference.media_reader made of it

A served line: ``error`` (the InputError's message) or ``crash`` (any other exception, with its traceback),
else ``kind``, ``count``, ``ids``, ``sizes`` (full width, height), ``reduced`` (the decoded frame's width,
height), ``damaged``, ``means`` (each decoded frame's mean intensity) and ``warnings``.
"""

from __future__ import annotations

import importlib.util
import json
import sys
import traceback
from pathlib import Path

import cv2
import numpy as np

SOURCE = Path(__file__).resolve().parents[1] / "src" / "drpose" / "inference" / "media_reader.py"
VIDEO_FRAMES = 12
# Frame k of a seed video is uniformly grey at this level (plus its number): a frame replaced by another shows.
LEVELS = [30 + 20 * k for k in range(VIDEO_FRAMES)]


def load_reader():
    spec = importlib.util.spec_from_file_location("_drpose_media_reader", SOURCE)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def write_video(path: Path, fourcc: str, frames: int) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 10.0, (96, 64))
    assert writer.isOpened(), path
    for k in range(frames):
        image = np.full((64, 96, 3), LEVELS[k], np.uint8)
        cv2.putText(image, str(k), (30, 45), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (255, 255, 255), 2)
        writer.write(image)
    writer.release()


def seeds(folder: Path) -> dict:
    """A photo-like gradient as PNG and JPEG, MJPG/AVI and MP4V/MP4 videos, and both with no frame."""
    folder.mkdir(parents=True, exist_ok=True)
    y, x = np.mgrid[0:120, 0:160]
    image = np.stack([x * 255 // 159, y * 255 // 119, (x + y) % 256], axis=-1).astype(np.uint8)
    cv2.imwrite(str(folder / "seed.png"), image)
    cv2.imwrite(str(folder / "seed.jpg"), image, [cv2.IMWRITE_JPEG_QUALITY, 90])
    write_video(folder / "seed.avi", "MJPG", VIDEO_FRAMES)
    write_video(folder / "seed.mp4", "mp4v", VIDEO_FRAMES)
    write_video(folder / "empty.avi", "MJPG", 0)
    write_video(folder / "empty.mp4", "mp4v", 0)
    return {"image_size": [160, 120], "video_frames": VIDEO_FRAMES, "levels": LEVELS}


def probe(reader, path: Path) -> dict:
    try:
        media = reader.open_input(path)
        frames = list(media.frames)
    except reader.InputError as err:
        return {"error": str(err)}
    except Exception:  # reported to the test, which fails on it
        return {"crash": traceback.format_exc()}
    return {"kind": media.kind, "count": media.count, "ids": [f.frame_id for f in frames],
            "sizes": [[f.width, f.height] for f in frames],
            "reduced": [[f.bgr.shape[1], f.bgr.shape[0]] for f in frames],
            "damaged": [f.damaged for f in frames], "means": [float(f.bgr.mean()) for f in frames],
            "warnings": media.warnings}


def main() -> None:
    if sys.argv[1] == "seeds":
        print(json.dumps(seeds(Path(sys.argv[2]))), flush=True)
        return
    reader = load_reader()
    for line in sys.stdin:
        print(json.dumps(probe(reader, Path(line.rstrip("\n")))), flush=True)


if __name__ == "__main__":
    main()
