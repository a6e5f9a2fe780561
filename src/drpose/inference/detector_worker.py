"""BlazePose (MediaPipe 0.10.14) on an image, a folder of images or a video; also the overlay MP4 writer.

This file runs under the detector environment's Python (``make install-detector``: ``.venv-detector/``)
and imports only NumPy, OpenCV and MediaPipe (and its sibling files by path): drpose and its NumPy 2 / protobuf 7 stack are not installed
there. drpose runs it through :mod:`drpose.inference.detector`; they exchange plain-array ``.npz`` files.

    python detector_worker.py detect <image|video|folder> <out.npz> [--box X0 Y0 X1 Y1]
    python detector_worker.py read-frames <image|video|folder>   (frames on stdout: int32 h, w, then RGB)
    python detector_worker.py write-video <out.mp4> <width> <height> <fps>   (raw RGB frames on stdin)

``detect`` writes ``landmarks`` (N, 33, 2) pixels (NaN where no person was found), ``visibility`` (N, 33)
(MediaPipe's per-landmark likelihood of being visible, 0 where no person), ``detected`` (N,), ``sizes``
(N, 2) width and height, ``fps`` (the video's rate, NaN for images), ``frame_ids`` (N,), ``kind``
(image | folder | video), ``detect_seconds`` (time spent in BlazePose), ``damaged`` (N,) (frames decoded
only in part) and ``warnings`` (what could not be read: :mod:`drpose.inference.media_reader`, which decodes
the input and reduces large frames; landmarks are in full-resolution pixels). It prints ``progress i n``
lines on stdout (n = 0 when the frame count is unknown). A user mistake (unreadable file, empty folder)
prints one ``error: ...`` line on stderr and exits with code 2.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import cv2
import numpy as np


def _sibling(name: str):
    """A module file beside this one, loaded by path: the detector environment has no drpose package."""
    spec = importlib.util.spec_from_file_location(f"_drpose_{name}", Path(__file__).with_name(f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


media_reader = _sibling("media_reader")
InputError = media_reader.InputError

NUM_LANDMARKS = 33
# The wheel ships pose_landmark_full.tflite only: complexity 1. Lite (0) and heavy (2) would be downloaded.
MODEL_COMPLEXITY = 1
# Finding and following the person (Follower; docs/keypoints.md, "Which person").
UPSCALE = 384  # a crop is enlarged (bicubic) until its longer side has this many pixels
MIN_MEAN_VISIBILITY = 0.5  # a tile's find counts as a person from this mean landmark visibility on
FOLLOW_CROP = 2.0  # side of the follow crop, in person sizes (the longer side of the landmark box)
TIGHT_CROP = 1.4  # the second try when BlazePose finds nobody, or someone else, in the first
GATE = 0.35  # the followed person's box centre may be this many person sizes from where it was expected
SIZE_GATE = (0.7, 1.4)  # and its size this share of the last one
PATIENCE_S = 1.0  # seconds of video without the person before the whole frame is searched again
SEARCH_EVERY = 5  # while nobody is found, the tiles are searched on every 5th frame (the whole frame on each)


def crop_box(box: list[float] | None, width: int, height: int) -> tuple[int, int, int, int]:
    """The pixel box (x0, y0, x1, y1) inside the frame that the detector sees (the whole frame without one)."""
    if box is None:
        return 0, 0, width, height
    x0, y0 = max(0, int(np.floor(box[0]))), max(0, int(np.floor(box[1])))
    x1, y1 = min(width, int(np.ceil(box[2]))), min(height, int(np.ceil(box[3])))
    if x1 - x0 < 2 or y1 - y0 < 2:
        raise InputError(f"person_box {box} does not overlap the {width}x{height} frame")
    return x0, y0, x1, y1


def landmarks_in(pose, bgr: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray | None:
    """BlazePose on the crop ``box`` of the frame, enlarged to UPSCALE pixels: (33, 3) frame pixels and visibility."""
    h, w = bgr.shape[:2]
    x0, y0 = max(0, int(round(box[0]))), max(0, int(round(box[1])))
    x1, y1 = min(w, int(round(box[2]))), min(h, int(round(box[3])))
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    crop = bgr[y0:y1, x0:x1]
    scale = max(1.0, UPSCALE / max(crop.shape[:2]))
    if scale > 1.0:
        crop = cv2.resize(crop, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
    result = pose.process(np.ascontiguousarray(cv2.cvtColor(crop, cv2.COLOR_BGR2RGB)))
    if result.pose_landmarks is None:
        return None
    # landmarks are normalised to the crop: x / crop width, y / crop height
    return np.array([(x0 + p.x * (x1 - x0), y0 + p.y * (y1 - y0), p.visibility)
                     for p in result.pose_landmarks.landmark], dtype=np.float64)


def landmark_box(lm: np.ndarray) -> np.ndarray:
    """(x0, y0, x1, y1) of the landmarks BlazePose finds visible (all 33 when fewer than 4 are)."""
    seen = lm[:, 2] >= 0.3
    xy = lm[seen, :2] if seen.sum() >= 4 else lm[:, :2]
    return np.concatenate([xy.min(axis=0), xy.max(axis=0)])


def centre_and_size(lm: np.ndarray) -> tuple[np.ndarray, float]:
    """The landmark box's centre and its longer side (the person's size in pixels, at least 1)."""
    b = landmark_box(lm)
    return (b[:2] + b[2:]) / 2, max(float(max(b[2] - b[0], b[3] - b[1])), 1.0)


def tiles(region: tuple[int, int, int, int]) -> list[tuple[int, int, int, int]]:
    """Square tiles of half the region's shorter side, overlapping by half, covering the region."""
    x0, y0, x1, y1 = region
    side = max(min(x1 - x0, y1 - y0) // 2, 32)

    def starts(lo: int, hi: int) -> list[int]:
        if hi - lo <= side:
            return [lo]
        return sorted(set(range(lo, hi - side + 1, side // 2)) | {hi - side})

    return [(x, y, x + side, y + side) for y in starts(y0, y1) for x in starts(x0, x1)]


def search(pose, bgr: np.ndarray, region: tuple[int, int, int, int], with_tiles: bool = True) -> list[np.ndarray]:
    """People in ``region``: BlazePose on the whole region; if it finds nobody, on each tile of it (small people).

    A tile's find counts when its mean landmark visibility is at least MIN_MEAN_VISIBILITY.
    """
    whole = landmarks_in(pose, bgr, region)
    if whole is not None or not with_tiles:
        return [] if whole is None else [whole]
    found = [landmarks_in(pose, bgr, t) for t in tiles(region)]
    return [lm for lm in found if lm is not None and lm[:, 2].mean() >= MIN_MEAN_VISIBILITY]


def largest(candidates: list[np.ndarray]) -> np.ndarray:
    """The candidate whose landmark box has the largest area."""
    return max(candidates, key=lambda lm: float(np.prod(np.diff(landmark_box(lm).reshape(2, 2), axis=0))))


class Follower:
    """One person through a video: found by :func:`search`, then followed in a crop around them (docs/keypoints.md).

    Each frame BlazePose looks at a square crop of FOLLOW_CROP person sizes around where the person should be
    (last box centre plus the recent motion), enlarged to UPSCALE pixels, so a person of 80 pixels is seen
    as one of about 190. What it finds there is the same person when its box centre is within GATE person
    sizes of the expected one and its size within SIZE_GATE of the last; if not, a tighter crop (TIGHT_CROP)
    is tried, and if that fails too the frame has no person.
    After PATIENCE_S seconds without them it searches the whole frame (``person_box``, until someone was
    found) again and takes the person nearest to where the lost one was last seen (the largest, the first time).
    """

    def __init__(self, pose, region: tuple[int, int, int, int], fps: float) -> None:
        self.pose, self.region = pose, region
        self.patience = max(1, int(round(PATIENCE_S * fps))) if np.isfinite(fps) and fps > 0 else 10
        self.last: np.ndarray | None = None  # the last landmarks found
        self.velocity = np.zeros(2)  # pixels per frame of the box centre, smoothed
        self.lost = 0  # frames since the person was last found
        self.failed_searches = 0  # frames searched in vain since the search began

    def __call__(self, bgr: np.ndarray) -> np.ndarray | None:
        lm = self._follow(bgr) if self.last is not None and self.lost < self.patience else None
        if lm is None and (self.last is None or self.lost >= self.patience):
            lm = self._search(bgr)
        if lm is None:
            self.lost += 1
            return None
        if self.last is not None and self.lost < self.patience:
            step = (centre_and_size(lm)[0] - centre_and_size(self.last)[0]) / (self.lost + 1)
            self.velocity = 0.5 * self.velocity + 0.5 * step
        else:
            self.velocity = np.zeros(2)
        self.last, self.lost = lm, 0
        return lm

    def _follow(self, bgr: np.ndarray) -> np.ndarray | None:
        centre, size = centre_and_size(self.last)
        expected = centre + self.velocity * (self.lost + 1)
        widen = 1.0 + 0.25 * min(self.lost, 4)  # a person lost for a few frames is looked for in a larger crop
        for crop in (FOLLOW_CROP * widen, TIGHT_CROP):  # the tight one leaves out a neighbour BlazePose preferred
            half = crop * size / 2
            lm = landmarks_in(self.pose, bgr, (*(expected - half), *(expected + half)))
            if lm is None:
                continue
            new_centre, new_size = centre_and_size(lm)
            if np.hypot(*(new_centre - expected)) <= GATE * size and SIZE_GATE[0] <= new_size / size <= SIZE_GATE[1]:
                return lm
        return None

    def _search(self, bgr: np.ndarray) -> np.ndarray | None:
        h, w = bgr.shape[:2]
        region = self.region if self.last is None else (0, 0, w, h)
        # the tiles (about 15 BlazePose runs) on every SEARCH_EVERY-th frame while nobody is found
        candidates = search(self.pose, bgr, region, with_tiles=self.failed_searches % SEARCH_EVERY == 0)
        if not candidates:
            self.failed_searches += 1
            return None
        self.failed_searches = 0
        if self.last is None:
            return largest(candidates)
        seen = centre_and_size(self.last)[0]
        return min(candidates, key=lambda lm: float(np.hypot(*(centre_and_size(lm)[0] - seen))))


def detect(path: Path, out: Path, box: list[float] | None) -> None:
    import mediapipe as mp

    media = media_reader.open_input(path)
    # Every frame on its own (static mode): the Follower, not MediaPipe's tracking, links a video's frames.
    pose = mp.solutions.pose.Pose(static_image_mode=True, model_complexity=MODEL_COMPLEXITY,
                                  enable_segmentation=False)
    ids, sizes, landmarks, visibility, detected, damaged = [], [], [], [], [], []
    seconds = 0.0
    follower: Follower | None = None
    for i, frame in enumerate(media.frames):
        bgr, (sx, sy) = frame.bgr, frame.scale  # a large frame is reduced (media_reader.DETECT_MAX_PIXELS)
        x0, y0, x1, y1 = crop_box(box, frame.width, frame.height)  # full-resolution pixels
        region = (int(x0 / sx), int(y0 / sy), int(np.ceil(x1 / sx)), int(np.ceil(y1 / sy)))
        start = time.perf_counter()
        if media.kind == "video":
            follower = follower or Follower(pose, region, media.fps)
            lm = follower(bgr)
        else:  # a photo: the person BlazePose finds in the whole image (box), else the largest in its tiles
            candidates = search(pose, bgr, region)
            lm = largest(candidates) if candidates else None
        seconds += time.perf_counter() - start
        xy = np.full((NUM_LANDMARKS, 2), np.nan, dtype=np.float32)
        vis = np.zeros(NUM_LANDMARKS, dtype=np.float32)
        if lm is not None:  # back to full-resolution pixels
            xy[:], vis[:] = lm[:, :2] * (sx, sy), lm[:, 2]
        ids.append(frame.frame_id)
        sizes.append((frame.width, frame.height))
        landmarks.append(xy)
        visibility.append(vis)
        detected.append(lm is not None)
        damaged.append(frame.damaged)
        print(f"progress {i + 1} {media.count}", flush=True)
    pose.close()
    tmp = out.with_name(out.name + ".part.npz")
    np.savez(tmp, landmarks=np.stack(landmarks), visibility=np.stack(visibility),
             detected=np.array(detected), damaged=np.array(damaged), sizes=np.array(sizes, dtype=np.int64),
             fps=np.float64(media.fps), frame_ids=np.array(ids), kind=np.array(media.kind),
             detect_seconds=np.float64(seconds), warnings=np.array(media.warnings, dtype=str))
    tmp.replace(out)


def read_frames(path: Path) -> None:
    """Each frame (reduced like the detector's) as a little-endian int32 header (height, width) and its RGB
    bytes, on stdout."""
    out = sys.stdout.buffer
    for frame in media_reader.open_input(path).frames:
        out.write(np.array(frame.bgr.shape[:2], dtype="<i4").tobytes())
        out.write(np.ascontiguousarray(cv2.cvtColor(frame.bgr, cv2.COLOR_BGR2RGB)).tobytes())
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
