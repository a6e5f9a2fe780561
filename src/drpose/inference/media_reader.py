"""Photos, folders of photos and videos decoded by OpenCV for the detector, saying what could not be read.

The contract (docs/keypoints.md, "Damaged photos and videos"): an input either gives frames for what was
decoded, with a warning for each thing that was not, or raises :class:`InputError` (one ``error:`` line
naming the file, exit code 2). A frame that could not be decoded is never replaced by another.

- A photo whose data ends early or fails its checksum (:mod:`drpose.inference.media_checks`; OpenCV would
  decode it half grey without a word) is kept, marked ``damaged`` (predict.py flags it ``valid=False``),
  with a warning that says "truncated" or "corrupt". One OpenCV cannot decode at all is an error.
- In a folder, an image that cannot be decoded is left out with a warning naming it; the others are kept.
  A folder none of whose images can be read is an error.
- A video that stops before the frame count in its container gives the frames read and the warning
  "read N of M frames"; its last frame read is marked ``damaged`` (it may have been cut). A video with no
  decodable frame is an error.
- The file's content decides between photo and video, not its extension (a mismatch is a warning).

Memory: a photo above MAX_IMAGE_PIXELS is refused before it is decoded (its header gives the size); a frame
above DETECT_MAX_PIXELS is reduced to it at once (a JPEG is decoded at 1/2, 1/4 or 1/8 by libjpeg), so the
detector never holds a full-resolution copy beside the decoded one. Each :class:`Frame` keeps its full
width and height, to map keypoints back to full-resolution pixels.

Runs in the detector environment (NumPy, OpenCV; :mod:`drpose.inference.media_checks` loaded by path).
"""

from __future__ import annotations

import importlib.util
import math
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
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


media_checks = sys.modules.get("_drpose_media_checks") or _sibling("media_checks")

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")
_SUFFIX_FORMAT = {".jpg": "jpeg", ".jpeg": "jpeg", ".png": "png", ".bmp": "bmp", ".tif": "tiff", ".tiff": "tiff",
                  ".webp": "webp"}
MAX_IMAGE_PIXELS = media_checks.MAX_IMAGE_PIXELS
DETECT_MAX_PIXELS = media_checks.DETECT_MAX_PIXELS
_REDUCED = {2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4, 8: cv2.IMREAD_REDUCED_COLOR_8}


class InputError(Exception):
    """The input cannot be read: reported as one ``error:`` line, exit code 2."""


@dataclass
class Frame:
    """One decoded frame, reduced to at most DETECT_MAX_PIXELS; ``width``/``height`` are its full size."""

    frame_id: str
    bgr: np.ndarray  # (h, w, 3) uint8, h * w <= DETECT_MAX_PIXELS
    width: int
    height: int
    damaged: bool = False  # decoded only in part (a truncated or corrupt file)

    @property
    def scale(self) -> tuple[float, float]:
        """Full-resolution pixels per pixel of ``bgr``, along x and y."""
        return self.width / self.bgr.shape[1], self.height / self.bgr.shape[0]


@dataclass
class MediaInput:
    """What :func:`open_input` found: kind (image | folder | video), the frames expected (a video's container
    count, 0 when unknown), the frame rate (NaN for photos), the frames, and the warnings (filled as the
    frames are read)."""

    kind: str
    count: int
    fps: float
    frames: Iterator[Frame]
    warnings: list[str] = field(default_factory=list)


def reduce(bgr: np.ndarray, max_pixels: int = DETECT_MAX_PIXELS) -> np.ndarray:
    """``bgr`` shrunk (area averaging, aspect kept) to at most ``max_pixels``; unchanged when it fits."""
    h, w = bgr.shape[:2]
    if h * w <= max_pixels:
        return bgr
    s = math.sqrt(max_pixels / (h * w))
    size = (max(1, math.floor(w * s)), max(1, math.floor(h * s)))
    return cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)


def jpeg_reduction(pixels: int) -> int:
    """The largest libjpeg scale 1/k (k = 1, 2, 4, 8) that still leaves at least DETECT_MAX_PIXELS."""
    return max([k for k in (1, 2, 4, 8) if k == 1 or pixels / (k * k) >= DETECT_MAX_PIXELS])


def _full_size(check, decoded: np.ndarray, k: int) -> tuple[int, int]:
    """The photo's full (width, height): the header's (swapped when OpenCV applied an EXIF rotation), else
    the decoded size (k = 1 then)."""
    h, w = decoded.shape[:2]
    if check.width is None or check.height is None:
        return w, h
    as_is = abs(math.ceil(check.width / k) - w) + abs(math.ceil(check.height / k) - h)
    turned = abs(math.ceil(check.height / k) - w) + abs(math.ceil(check.width / k) - h)
    return (check.height, check.width) if turned < as_is else (check.width, check.height)


def read_image(path: Path, warnings: list[str]) -> Frame:
    """One photo (module docstring): a :class:`Frame`, or :class:`InputError` naming ``path``."""
    check = media_checks.check_image_file(path)
    if check.pixels is not None and check.pixels > MAX_IMAGE_PIXELS:
        raise InputError(f"{path}: the image is {check.width} x {check.height} = {check.pixels / 1e6:.0f} "
                         f"megapixels, above the limit of {MAX_IMAGE_PIXELS / 1e6:.0f}: downscale it first")
    k = jpeg_reduction(check.pixels) if check.format == "jpeg" and check.pixels else 1
    bgr = cv2.imread(str(path), _REDUCED[k] if k > 1 else cv2.IMREAD_COLOR)
    if bgr is None or bgr.size == 0:
        why = check.damage or ("its first bytes are those of no image format OpenCV reads (PNG, JPEG, BMP, TIFF, "
                               "WebP)" if check.format == "unknown" else
                               f"OpenCV cannot decode this {check.format.upper()} (corrupt, or above "
                               f"{MAX_IMAGE_PIXELS / 1e6:.0f} megapixels)")
        raise InputError(f"{path}: cannot read the image: {why}")
    expected = _SUFFIX_FORMAT.get(path.suffix.lower())
    if check.format != "unknown" and expected != check.format:
        warnings.append(f"{path}: the file is a {check.format.upper()} image, not what its extension "
                        f"{path.suffix or '(none)'} says; read as a {check.format.upper()}")
    if check.damage:
        warnings.append(f"{path}: the image is {check.damage}; OpenCV decoded only part of it (the rest "
                        f"filled grey): its pose is kept but flagged valid=False")
    width, height = _full_size(check, bgr, k)
    return Frame(path.name, reduce(bgr), width, height, damaged=check.damage is not None)


def folder_frames(folder: Path, images: list[Path], warnings: list[str]) -> Iterator[Frame]:
    """The folder's readable images in name order; the others left out with a warning naming each."""
    failed = []
    for p in images:
        try:
            frame = read_image(p, warnings)
        except InputError as err:
            failed.append(str(err))
            warnings.append(f"left out of the folder's results: {err}")
            continue
        yield frame
    if len(failed) == len(images):
        raise InputError(f"{folder}: none of its {len(images)} images can be read: " + "; ".join(failed))


def video_frames(cap: cv2.VideoCapture, path: Path, count: int, warnings: list[str]) -> Iterator[Frame]:
    """The video's frames until OpenCV can decode no more; fewer than ``count`` is a warning."""
    i = 0
    ok, frame = cap.read()
    while ok:
        following_ok, following = cap.read()
        # the last frame of a video cut short may itself be cut: marked damaged (valid=False)
        cut = not following_ok and 0 < count and i + 1 < count
        yield Frame(str(i), reduce(frame), frame.shape[1], frame.shape[0], damaged=cut)
        ok, frame, i = following_ok, following, i + 1
    cap.release()
    if i == 0:
        raise InputError(f"{path}: OpenCV opened the video but could not decode a single frame "
                         f"(its container says it holds {count} frames)")
    if count > i:
        warnings.append(f"{path}: read {i} of {count} frames (the count in its container): the video is "
                        f"truncated or its last {count - i} frames cannot be decoded; results are for the {i} "
                        f"frames read, the last of them flagged valid=False")


def open_input(path: Path) -> MediaInput:
    """A photo, a folder of photos (those with IMAGE_SUFFIXES) or a video, by content (module docstring)."""
    if not path.exists():
        raise InputError(f"{path}: no such file or folder; give an image, a video or a folder of images")
    warnings: list[str] = []
    if path.is_dir():
        images = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
        if not images:
            raise InputError(f"{path}: the folder holds no image ({', '.join(IMAGE_SUFFIXES)})")
        return MediaInput("folder", len(images), math.nan, folder_frames(path, images, warnings), warnings)
    if media_checks.check_image_file(path).format != "unknown" or path.suffix.lower() in IMAGE_SUFFIXES:
        return MediaInput("image", 1, math.nan, iter([read_image(path, warnings)]), warnings)
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise InputError(f"{path}: not an image ({', '.join(IMAGE_SUFFIXES)}) and OpenCV cannot open it as a "
                         f"video (not a video, or its index is missing: an MP4 cut short)")
    fps = float(cap.get(cv2.CAP_PROP_FPS))
    count = max(int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), 0)
    return MediaInput("video", count, fps if fps > 0 else math.nan, video_frames(cap, path, count, warnings),
                      warnings)
