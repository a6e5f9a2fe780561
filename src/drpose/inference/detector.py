"""2D keypoints from images and videos: MediaPipe BlazePose, run in its own environment.

mediapipe 0.10.14 (the last release whose wheel ships the BlazePose models) needs NumPy 1.x and
protobuf < 5, drpose's environment has NumPy 2 and protobuf 7. So ``make install-detector`` builds
``.venv-detector/`` and drpose runs :mod:`drpose.inference.detector_worker` there as a subprocess; they
exchange plain-array ``.npz`` files (read with ``allow_pickle=False``) and raw RGB frames on pipes.

Which person: BlazePose's pose solution finds one person per image it is given. The worker gives it the
whole frame, else tiles of it (small people), and takes the largest person found; in a video it then
follows that person in a crop around their last position (``Follower``), searching again after 1 s without
them (it may then pick someone else). ``person_box`` restricts the search to a pixel box, to choose the
person (docs/keypoints.md, "Which person").
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drpose.errors import UserError
from drpose.inference.blazepose import NUM_BLAZEPOSE
from drpose.inference.media_checks import MAX_IMAGE_PIXELS

log = logging.getLogger("drpose")
WORKER = Path(__file__).with_name("detector_worker.py")
KEYPOINT_SUFFIXES = (".json", ".npy", ".npz")
# Where ``make install-detector`` puts the environment: the repository root (also for an editable install).
DEFAULT_VENV = Path(__file__).resolve().parents[3] / ".venv-detector"
# Run the worker file without putting its folder on sys.path (it must not import drpose's modules).
_RUN_WORKER = "import runpy, sys; sys.argv = sys.argv[1:]; runpy.run_path(sys.argv[0], run_name='__main__')"
# Quiet MediaPipe's C++ logging (TFLite delegate notices) unless a run fails.
_QUIET = {"GLOG_minloglevel": "2", "TF_CPP_MIN_LOG_LEVEL": "2"}
# OpenCV refuses to decode images above this (the formats whose size media_checks does not read: BMP, TIFF, WebP).
_LIMITS = {"OPENCV_IO_MAX_IMAGE_PIXELS": str(MAX_IMAGE_PIXELS)}


@dataclass(frozen=True)
class Detections:
    """BlazePose's output for every frame of the input (frames without a person included)."""

    landmarks: np.ndarray  # (N, 33, 2) pixels, NaN where no person was found
    visibility: np.ndarray  # (N, 33) MediaPipe's visibility score, 0 where no person
    detected: np.ndarray  # (N,) bool
    sizes: np.ndarray  # (N, 2) width, height in pixels
    fps: float  # the video's frame rate, NaN for images
    frame_ids: list[str]  # image file names or video frame indices
    kind: str  # image | folder | video
    detect_seconds: float  # time inside BlazePose (decoding excluded)
    damaged: np.ndarray  # (N,) bool: decoded only in part (a truncated photo, a video's last frame read)
    warnings: list[str]  # what could not be read (drpose.inference.media_reader), logged by detect()

    def __len__(self) -> int:
        return len(self.landmarks)


def is_keypoint_file(path: str | Path) -> bool:
    """Keypoint files (``.json``/``.npy``/``.npz``) go to the file readers, anything else to the detector."""
    return Path(path).suffix.lower() in KEYPOINT_SUFFIXES


def detector_python(python: str | None = None) -> Path:
    """The detector environment's interpreter: ``python`` when given, else ``.venv-detector/bin/python``."""
    path = Path(python) if python else DEFAULT_VENV / "bin" / "python"
    if not path.is_file():
        raise UserError(f"the detector environment is missing ({path} does not exist): run `make install-detector` "
                        f"in the drpose checkout, or give detector.python=<python with mediapipe==0.10.14>")
    return path


def _worker(python: Path, *args: str) -> list[str]:
    return [str(python), "-c", _RUN_WORKER, str(WORKER), *args]


def _env() -> dict[str, str]:
    return {**os.environ, **_QUIET, **_LIMITS}


def _failed(what: str, rc: int, stderr: str) -> Exception:
    """A worker's exit: code 2 with an ``error:`` line is a user mistake, anything else a crash (with its log)."""
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("error: ")]
    if rc == 2 and errors:
        return UserError(errors[-1].removeprefix("error: "))
    missing = [m for m in ("mediapipe", "cv2") if f"No module named '{m}'" in stderr]
    if missing:
        return UserError(f"the detector environment has no {missing[0]} module: run `make install-detector` "
                         f"(or give detector.python=<python with mediapipe==0.10.14>)")
    tail = "\n".join(lines[-20:])
    return RuntimeError(f"the detector's {what} failed (exit code {rc}); its output:\n{tail}")


def detect(path: str | Path, python: str | None = None, box: list[float] | None = None,
           progress: bool = True) -> Detections:
    """BlazePose on an image, a folder of images (name order) or a video; one entry per frame decoded.

    What could not be read (:mod:`drpose.inference.media_reader`) is logged as one WARNING line each."""
    from tqdm import tqdm

    path = Path(path)
    if not path.exists():
        raise UserError(f"input {path} does not exist: give an image, a video, a folder of images or a "
                        f"keypoint file ({', '.join(KEYPOINT_SUFFIXES)})")
    py = detector_python(python)
    with tempfile.TemporaryDirectory(prefix="drpose-detect-") as tmp:
        out = Path(tmp) / "detections.npz"
        args = ["detect", str(path), str(out)] + (["--box", *map(str, box)] if box is not None else [])
        with tempfile.TemporaryFile(mode="w+") as err:
            proc = subprocess.Popen(_worker(py, *args), stdout=subprocess.PIPE, stderr=err, text=True, env=_env())
            bar = None  # made at the first frame: an input that cannot be read prints no bar, only the error
            assert proc.stdout is not None
            for line in proc.stdout:
                if line.startswith("progress "):
                    done, total = map(int, line.split()[1:3])
                    if bar is None:
                        bar = tqdm(total=total or None, desc="detector", unit="frame", disable=not progress,
                                   file=sys.stderr)
                    bar.update(done - bar.n)
            if bar is not None:
                bar.close()
            rc = proc.wait()
            err.seek(0)
            if rc != 0:
                raise _failed("detection", rc, err.read())
        det = read_detections(out)
    for warning in det.warnings:
        log.warning(warning)
    return det


def read_detections(path: Path) -> Detections:
    """The worker's ``.npz`` (plain arrays only), checked."""
    with np.load(path, allow_pickle=False) as d:
        det = Detections(
            landmarks=d["landmarks"].astype(np.float64), visibility=d["visibility"].astype(np.float64),
            detected=d["detected"].astype(bool), sizes=d["sizes"].astype(np.int64), fps=float(d["fps"]),
            frame_ids=[str(f) for f in d["frame_ids"]], kind=str(d["kind"]),
            detect_seconds=float(d["detect_seconds"]), damaged=d["damaged"].astype(bool),
            warnings=[str(w) for w in d["warnings"]],
        )
    n = len(det.landmarks)
    if det.landmarks.shape != (n, NUM_BLAZEPOSE, 2) or det.visibility.shape != (n, NUM_BLAZEPOSE) \
            or det.sizes.shape != (n, 2) or len(det.frame_ids) != n or det.damaged.shape != (n,) or n == 0:
        raise RuntimeError(f"detector output {path} is malformed: landmarks {det.landmarks.shape}, "
                           f"visibility {det.visibility.shape}, sizes {det.sizes.shape}, {len(det.frame_ids)} ids")
    return det


def read_frames(path: str | Path, python: str | None = None) -> Iterator[np.ndarray]:
    """The input's frames as RGB uint8 (H, W, 3), decoded by OpenCV in the detector environment; like the
    detector's, a frame above ``media_checks.DETECT_MAX_PIXELS`` comes reduced to it."""
    py = detector_python(python)
    with tempfile.TemporaryFile(mode="w+b") as err:
        proc = subprocess.Popen(_worker(py, "read-frames", str(path)), stdout=subprocess.PIPE, stderr=err, env=_env())
        assert proc.stdout is not None
        try:
            while header := proc.stdout.read(8):
                h, w = np.frombuffer(header, dtype="<i4")
                data = proc.stdout.read(int(h) * int(w) * 3)
                yield np.frombuffer(data, np.uint8).reshape(int(h), int(w), 3)
        finally:
            proc.stdout.close()
            rc = proc.wait()
        err.seek(0)
        if rc != 0:
            raise _failed("frame reader", rc, err.read().decode(errors="replace"))


class VideoWriter:
    """An MP4 (OpenCV's MPEG-4 Part 2 'mp4v') written by the detector environment from RGB frames."""

    def __init__(self, path: Path, width: int, height: int, fps: float, python: str | None = None) -> None:
        self.size = (height, width, 3)
        self._err = tempfile.TemporaryFile(mode="w+b")
        cmd = _worker(detector_python(python), "write-video", str(path), str(width), str(height), f"{fps:g}")
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=self._err, env=_env())

    def write(self, rgb: np.ndarray) -> None:
        if rgb.shape != self.size or rgb.dtype != np.uint8:
            raise ValueError(f"VideoWriter: frames must be uint8 {self.size}, found {rgb.dtype} {rgb.shape}")
        assert self._proc.stdin is not None
        self._proc.stdin.write(np.ascontiguousarray(rgb).tobytes())

    def close(self) -> None:
        assert self._proc.stdin is not None
        self._proc.stdin.close()
        rc = self._proc.wait()
        self._err.seek(0)
        log = self._err.read().decode(errors="replace")
        self._err.close()
        if rc != 0:
            raise _failed("video writer", rc, log)
