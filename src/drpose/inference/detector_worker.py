"""BlazePose (MediaPipe 0.10.14) on an image, a folder of images or a video; also the overlay MP4 writer.

This file runs under the detector environment's Python (``make install-detector``: ``.venv-detector/``)
and imports only NumPy, OpenCV and MediaPipe: drpose and its NumPy 2 / protobuf 7 stack are not installed
there. drpose runs it through :mod:`drpose.inference.detector`; they exchange plain-array ``.npz`` files.

    python detector_worker.py detect <image|video|folder> <out.npz> [--box X0 Y0 X1 Y1]
    python detector_worker.py read-frames <image|video|folder>   (frames on stdout: int32 h, w, then RGB)
    python detector_worker.py write-video <out.mp4> <width> <height> <fps>   (raw RGB frames on stdin)

``detect`` writes ``landmarks`` (N, 33, 2) pixels (NaN where no person was found), ``visibility`` (N, 33)
(MediaPipe's per-landmark likelihood of being visible, 0 where no person), ``detected`` (N,), ``sizes``
(N, 2) width and height, ``fps`` (the video's rate, NaN for images), ``frame_ids`` (N,), ``kind``
(image | folder | video) and ``detect_seconds`` (time spent in BlazePose). It prints ``progress i n``
lines on stdout (n = 0 when the frame count is unknown). A user mistake (unreadable file, empty folder)
prints one ``error: ...`` line on stderr and exits with code 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")
NUM_LANDMARKS = 33
# The wheel ships pose_landmark_full.tflite only: complexity 1. Lite (0) and heavy (2) would be downloaded.
MODEL_COMPLEXITY = 1


class InputError(Exception):
    """The input cannot be read: reported as one ``error:`` line, exit code 2."""


def image_frames(paths: list[Path]):
    """(frame id, BGR image) for each image file, in the given order."""
    for p in paths:
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is None:
            raise InputError(f"{p}: OpenCV cannot read this image (corrupt, or not an image format it knows)")
        yield p.name, img


def video_frames(cap: cv2.VideoCapture, path: Path):
    """(frame index, BGR frame) until the video ends."""
    i = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            if i == 0:
                raise InputError(f"{path}: OpenCV opened the video but could not decode a single frame")
            return
        yield str(i), frame
        i += 1


def open_input(path: Path) -> tuple[str, int, float, object]:
    """(kind, frame count or 0, fps, frame iterator) of an image, a folder of images or a video."""
    if not path.exists():
        raise InputError(f"{path}: no such file or folder; give an image, a video or a folder of images")
    if path.is_dir():
        images = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
        if not images:
            raise InputError(f"{path}: the folder holds no image ({', '.join(IMAGE_SUFFIXES)})")
        return "folder", len(images), float("nan"), image_frames(images)
    if path.suffix.lower() in IMAGE_SUFFIXES:
        return "image", 1, float("nan"), image_frames([path])
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise InputError(f"{path}: not an image ({', '.join(IMAGE_SUFFIXES)}) and OpenCV cannot open it as a video")
    fps = float(cap.get(cv2.CAP_PROP_FPS))
    count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    return "video", max(count, 0), fps if fps > 0 else float("nan"), video_frames(cap, path)


def crop_box(box: list[float] | None, width: int, height: int) -> tuple[int, int, int, int]:
    """The pixel box (x0, y0, x1, y1) inside the frame that the detector sees (the whole frame without one)."""
    if box is None:
        return 0, 0, width, height
    x0, y0 = max(0, int(np.floor(box[0]))), max(0, int(np.floor(box[1])))
    x1, y1 = min(width, int(np.ceil(box[2]))), min(height, int(np.ceil(box[3])))
    if x1 - x0 < 2 or y1 - y0 < 2:
        raise InputError(f"person_box {box} does not overlap the {width}x{height} frame")
    return x0, y0, x1, y1


def detect(path: Path, out: Path, box: list[float] | None) -> None:
    import mediapipe as mp

    kind, count, fps, frames = open_input(path)
    static = kind != "video"  # photos: each on its own; video: BlazePose tracks its person frame to frame
    pose = mp.solutions.pose.Pose(static_image_mode=static, model_complexity=MODEL_COMPLEXITY,
                                  enable_segmentation=False)
    ids, sizes, landmarks, visibility, detected = [], [], [], [], []
    seconds = 0.0
    for i, (frame_id, bgr) in enumerate(frames):
        h, w = bgr.shape[:2]
        x0, y0, x1, y1 = crop_box(box, w, h)
        rgb = np.ascontiguousarray(cv2.cvtColor(bgr[y0:y1, x0:x1], cv2.COLOR_BGR2RGB))
        start = time.perf_counter()
        result = pose.process(rgb)
        seconds += time.perf_counter() - start
        xy = np.full((NUM_LANDMARKS, 2), np.nan, dtype=np.float32)
        vis = np.zeros(NUM_LANDMARKS, dtype=np.float32)
        found = result.pose_landmarks is not None
        if found:
            lm = result.pose_landmarks.landmark  # normalised to the crop: x / crop width, y / crop height
            xy[:] = [(x0 + p.x * (x1 - x0), y0 + p.y * (y1 - y0)) for p in lm]
            vis[:] = [p.visibility for p in lm]
        ids.append(frame_id)
        sizes.append((w, h))
        landmarks.append(xy)
        visibility.append(vis)
        detected.append(found)
        print(f"progress {i + 1} {count}", flush=True)
    pose.close()
    tmp = out.with_name(out.name + ".part.npz")
    np.savez(tmp, landmarks=np.stack(landmarks), visibility=np.stack(visibility),
             detected=np.array(detected), sizes=np.array(sizes, dtype=np.int64), fps=np.float64(fps),
             frame_ids=np.array(ids), kind=np.array(kind), detect_seconds=np.float64(seconds))
    tmp.replace(out)


def read_frames(path: Path) -> None:
    """Each frame as a little-endian int32 header (height, width) and its RGB bytes, on stdout."""
    out = sys.stdout.buffer
    for _, bgr in open_input(path)[3]:
        out.write(np.array(bgr.shape[:2], dtype="<i4").tobytes())
        out.write(np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)).tobytes())
    out.flush()


def write_video(out: Path, width: int, height: int, fps: float) -> None:
    """Raw RGB frames (height, width, 3) uint8 from stdin into an MP4 (MPEG-4 Part 2, OpenCV's 'mp4v')."""
    tmp = out.with_name(out.stem + ".part" + out.suffix)
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    if not writer.isOpened():
        raise InputError(f"{out}: OpenCV cannot write an MP4 here")
    size = width * height * 3
    n = 0
    while chunk := sys.stdin.buffer.read(size):
        if len(chunk) != size:
            raise RuntimeError(f"write-video: a partial frame of {len(chunk)} bytes (expected {size})")
        writer.write(cv2.cvtColor(np.frombuffer(chunk, np.uint8).reshape(height, width, 3), cv2.COLOR_RGB2BGR))
        n += 1
    writer.release()
    if n == 0:
        tmp.unlink(missing_ok=True)
        raise RuntimeError("write-video: no frame received")
    tmp.replace(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    d = sub.add_parser("detect")
    d.add_argument("input", type=Path)
    d.add_argument("output", type=Path)
    d.add_argument("--box", type=float, nargs=4, default=None, metavar=("X0", "Y0", "X1", "Y1"))
    r = sub.add_parser("read-frames")
    r.add_argument("input", type=Path)
    v = sub.add_parser("write-video")
    v.add_argument("output", type=Path)
    v.add_argument("width", type=int)
    v.add_argument("height", type=int)
    v.add_argument("fps", type=float)
    args = parser.parse_args(argv)
    try:
        if args.command == "detect":
            detect(args.input, args.output, args.box)
        elif args.command == "read-frames":
            read_frames(args.input)
        else:
            write_video(args.output, args.width, args.height, args.fps)
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
