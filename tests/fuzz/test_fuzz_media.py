"""Property: every damaged photo, video or folder either gives frames for what was decoded, with a warning
that says what was not, or one error that names the file (docs/keypoints.md, "Damaged photos and videos").

The byte-level checks (:mod:`drpose.inference.media_checks`, standard library) run in drpose's environment.
The decoding (:mod:`drpose.inference.media_reader`, OpenCV) runs in the detector environment through
tests/media_probe.py, one process for the whole module; those tests skip, saying so, where
``make install-detector`` was not run. Profiles: tests/fuzzing.py (``make fuzz``: 2,000 examples per byte
check, 500 per decoding kind).
"""

from __future__ import annotations

import io
import json
import subprocess
import tempfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from drpose.inference.detector import DEFAULT_VENV
from drpose.inference.media_checks import (
    DETECT_MAX_PIXELS,
    PNG_SIGNATURE,
    check_image_bytes,
)

from fuzzing import PROFILE, mutated_bytes

PROBE = Path(__file__).resolve().parents[1] / "media_probe.py"
DETECTOR_PYTHON = DEFAULT_VENV / "bin" / "python"
needs_detector = pytest.mark.skipif(not DETECTOR_PYTHON.is_file(),
                                    reason=f"detector environment {DEFAULT_VENV} missing: run `make install-detector`")
DECODING = settings(max_examples=500) if PROFILE != "ci" else settings()  # each example decodes a file
VIDEO_LEVEL_TOLERANCE = 10.0  # a seed frame's mean grey is its level, plus at most ~6 for its white number


def _pil_bytes(fmt: str, size: tuple[int, int] = (160, 120), **options) -> bytes:
    y, x = np.mgrid[0:size[1], 0:size[0]]
    rgb = np.stack([x * 255 // max(size[0] - 1, 1), y * 255 // max(size[1] - 1, 1), (x * y) % 256], -1)
    buf = io.BytesIO()
    Image.fromarray(rgb.astype(np.uint8)).save(buf, format=fmt, **options)
    return buf.getvalue()


# Written by Pillow, another encoder than the OpenCV of the detector: a progressive JPEG has several scans.
PIL_SEEDS = {"png": _pil_bytes("PNG"), "jpeg": _pil_bytes("JPEG", quality=85),
             "progressive": _pil_bytes("JPEG", quality=85, progressive=True)}
SIGNATURE_LENGTH = {"png": len(PNG_SIGNATURE), "jpeg": 2, "progressive": 2}

# ----------------------------------------------------------------------------- byte checks (drpose's env)


def test_complete_images_are_complete_and_sized() -> None:
    for name, raw in PIL_SEEDS.items():
        check = check_image_bytes(raw)
        assert check.damage is None and (check.width, check.height) == (160, 120), (name, check)


@given(st.sampled_from(sorted(PIL_SEEDS)), st.data())
def test_every_prefix_is_truncated(name: str, data) -> None:
    """A file cut anywhere lacks the marker that closes it (PNG IEND, JPEG EOI): "truncated", never complete."""
    raw = PIL_SEEDS[name]
    cut = data.draw(st.integers(0, len(raw) - 1))
    check = check_image_bytes(raw[:cut])
    if cut < SIGNATURE_LENGTH[name]:
        assert check.format == "unknown"
    else:
        assert check.damage is not None and check.damage.startswith("truncated"), (cut, check)


@given(st.sampled_from(sorted(PIL_SEEDS)), st.data())
def test_mutated_images_are_checked_without_error(name: str, data) -> None:
    """Any bytes give an ImageCheck; an edited PNG never passes as a complete PNG (CRC-32 catches every edit
    of 8 bytes or fewer, and a deleted run of bytes breaks the chunk lengths or removes IHDR/IDAT/IEND)."""
    raw = data.draw(mutated_bytes(PIL_SEEDS[name]))
    check = check_image_bytes(raw)
    assert check.format in ("png", "jpeg", "bmp", "tiff", "webp", "unknown")
    assert check.width is None or (isinstance(check.width, int) and isinstance(check.height, int))
    if name == "png" and raw != PIL_SEEDS[name]:
        assert check.format != "png" or check.damage is not None, check


# ----------------------------------------------------------------------------- decoding (detector env)


class Probe:
    """tests/media_probe.py serving in the detector environment: one JSON answer per path."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen([str(DETECTOR_PYTHON), str(PROBE), "serve"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)

    def __call__(self, path: Path) -> dict:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(f"{path}\n")
        self.proc.stdin.flush()
        answer = json.loads(self.proc.stdout.readline())
        assert "crash" not in answer, f"{path}: {answer['crash']}"
        return answer

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait(timeout=30)


@pytest.fixture(scope="module")
def probe():
    p = Probe()
    yield p
    p.close()


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> tuple[Path, dict]:
    folder = tmp_path_factory.mktemp("media_seeds")
    out = subprocess.run([str(DETECTOR_PYTHON), str(PROBE), "seeds", str(folder)], capture_output=True, text=True,
                         check=True)
    return folder, json.loads(out.stdout)


def check_answer(answer: dict, path: Path) -> bool:
    """The contract's common part; True when frames were read."""
    if "error" in answer:
        assert str(path) in answer["error"], answer["error"]
        return False
    n = len(answer["ids"])
    assert n >= 1 and len(answer["sizes"]) == len(answer["damaged"]) == len(answer["means"]) == n
    for (w, h), (rw, rh) in zip(answer["sizes"], answer["reduced"]):
        assert w >= rw >= 1 and h >= rh >= 1 and rw * rh <= DETECT_MAX_PIXELS
    return True


def _written(raw: bytes, name: str) -> tuple[tempfile.TemporaryDirectory, Path]:
    folder = tempfile.TemporaryDirectory()
    path = Path(folder.name) / name
    path.write_bytes(raw)
    return folder, path


def image_contract(probe: Probe, raw: bytes, name: str) -> dict:
    """A photo: an error naming it, or one frame; damaged (and said so) exactly when its bytes are."""
    folder, path = _written(raw, name)
    with folder:
        answer = probe(path)
        if check_answer(answer, path):
            assert answer["kind"] == "image" and len(answer["ids"]) == 1
            damage = check_image_bytes(raw).damage
            assert answer["damaged"] == [damage is not None]
            if damage is not None:
                assert any(str(path) in w and damage.split(":")[0] in w for w in answer["warnings"]), answer
    return answer


@needs_detector
@DECODING
@given(st.sampled_from(["seed.png", "seed.jpg"]), st.booleans(), st.data())
def test_damaged_photos(probe, seeds, name: str, cut_only: bool, data) -> None:
    """Cut (the issue's half-grey JPEG) or mutated: an error naming the file, or the photo flagged damaged."""
    raw = (seeds[0] / name).read_bytes()
    if cut_only:
        damaged = raw[:data.draw(st.integers(0, len(raw) - 1))]
    else:
        damaged = data.draw(mutated_bytes(raw))
    answer = image_contract(probe, damaged, name)
    if cut_only and "error" not in answer:
        assert any("truncated" in w for w in answer["warnings"])


@needs_detector
@DECODING
@given(st.sampled_from(["seed.avi", "seed.mp4"]), st.booleans(), st.data())
def test_damaged_videos(probe, seeds, name: str, cut_only: bool, data) -> None:
    """Cut or mutated MJPG/AVI and MP4V/MP4: an error naming the file, or the frames read, in order and
    unreplaced, with "read N of M frames" when fewer than the container's M were read."""
    folder, info = seeds
    raw, frames = (folder / name).read_bytes(), info["video_frames"]
    damaged = raw[:data.draw(st.integers(0, len(raw) - 1))] if cut_only else data.draw(mutated_bytes(raw))
    tmp, path = _written(damaged, name)
    with tmp:
        answer = probe(path)
        if not check_answer(answer, path):
            return
        n, count = len(answer["ids"]), answer["count"]
        assert answer["kind"] == "video" and answer["ids"] == [str(i) for i in range(n)]
        if count > n:
            assert any(f"read {n} of {count} frames" in w for w in answer["warnings"]), answer["warnings"]
            assert answer["damaged"][-1]
        if cut_only:  # a prefix holds the first frames and nothing else: each decoded one is the one written
            assert n <= frames and count in (0, frames)
            levels = np.array(info["levels"][:n - 1]) if n < frames else np.array(info["levels"][:n])
            assert (np.abs(np.array(answer["means"][:len(levels)]) - levels) < VIDEO_LEVEL_TOLERANCE).all()


SUFFIXES = [".png", ".jpg", ".jpeg", ".avi", ".mp4", ".txt", ""]


@needs_detector
@DECODING
@given(st.sampled_from(["seed.png", "seed.jpg", "seed.avi", "seed.mp4"]), st.sampled_from(SUFFIXES))
def test_wrong_extensions(probe, seeds, name: str, suffix: str) -> None:
    """A file under another extension: read by its content (a mismatch said), or an error naming it."""
    folder, info = seeds
    tmp, path = _written((folder / name).read_bytes(), "renamed" + suffix)
    with tmp:
        answer = probe(path)
        if not check_answer(answer, path):
            assert name.endswith((".avi", ".mp4")) and suffix in (".png", ".jpg", ".jpeg")  # a video named a photo
            return
        if name.endswith((".png", ".jpg")):
            assert answer["kind"] == "image" and answer["sizes"] == [info["image_size"]] and not any(answer["damaged"])
            fmt = "PNG" if name.endswith(".png") else "JPEG"
            mismatch = suffix != Path(name).suffix and not (fmt == "JPEG" and suffix == ".jpeg")
            assert any(fmt in w and str(path) in w for w in answer["warnings"]) == mismatch
        else:
            assert answer["kind"] == "video" and len(answer["ids"]) == info["video_frames"]


BAD_IMAGES = ["text", "empty", "cut", "mutated"]


@needs_detector
@DECODING
@given(st.integers(1, 3), st.integers(0, 3), st.sampled_from(BAD_IMAGES), st.sampled_from(["png", "jpg"]), st.data())
def test_folder_with_one_bad_image(probe, seeds, good: int, position: int, bad: str, fmt: str, data) -> None:
    """The good images are kept, in name order; the bad one is kept flagged damaged, or left out and named."""
    seed = (seeds[0] / f"seed.{fmt}").read_bytes()
    raw = {"text": b"not an image\n", "empty": b"", "cut": seed[:data.draw(st.integers(0, len(seed) - 1))],
           "mutated": data.draw(mutated_bytes(seed))}[bad]
    names = [f"img_{2 * k + 1}.{fmt}" for k in range(good)]
    bad_name = f"img_{2 * min(position, good)}.{fmt}"  # even numbers: between, before or after the good ones
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for n in names:
            (folder / n).write_bytes(seed)
        (folder / bad_name).write_bytes(raw)
        (folder / "notes.txt").write_text("not an image: ignored")
        answer = probe(folder)
        assert check_answer(answer, folder) and answer["kind"] == "folder"
        assert [i for i in answer["ids"] if i != bad_name] == sorted(names)
        if bad_name in answer["ids"]:
            damage = check_image_bytes(raw).damage
            assert answer["damaged"][answer["ids"].index(bad_name)] == (damage is not None)
        else:
            assert any(str(folder / bad_name) in w and "left out" in w for w in answer["warnings"]), answer


@needs_detector
def test_videos_without_frames_and_unreadable_folders_are_errors(probe, seeds, tmp_path) -> None:
    folder = seeds[0]
    for name in ("empty.avi", "empty.mp4"):
        assert str(folder / name) in probe(folder / name)["error"]
    bad = tmp_path / "all_bad"
    bad.mkdir()
    (bad / "a.png").write_bytes(b"")
    (bad / "b.jpg").write_text("text")
    error = probe(bad)["error"]
    assert str(bad) in error and str(bad / "a.png") in error and str(bad / "b.jpg") in error


@needs_detector
def test_large_photos_are_reduced_or_refused(probe, tmp_path) -> None:
    """Above DETECT_MAX_PIXELS a photo is decoded reduced (aspect kept, full size reported); a PNG whose header
    says 20000 x 20000 (400 megapixels) is refused before decoding."""
    for name, fmt, size in (("wide.png", "PNG", (3000, 1600)), ("big.jpg", "JPEG", (6000, 4000))):
        (tmp_path / name).write_bytes(_pil_bytes(fmt, size))
        answer = probe(tmp_path / name)
        (rw, rh), = answer["reduced"]
        assert answer["sizes"] == [list(size)] and rw * rh <= DETECT_MAX_PIXELS < size[0] * size[1]
        assert rw * rh > 0.95 * DETECT_MAX_PIXELS and abs(rw / rh - size[0] / size[1]) < 0.01
    raw = bytearray(_pil_bytes("PNG", (20, 20)))
    raw[16:24] = (20000).to_bytes(4, "big") * 2  # IHDR's width and height
    raw[29:33] = zlib.crc32(bytes(raw[12:29])).to_bytes(4, "big")  # and its CRC
    (tmp_path / "huge.png").write_bytes(bytes(raw))
    error = probe(tmp_path / "huge.png")["error"]
    assert str(tmp_path / "huge.png") in error and "400 megapixels" in error
