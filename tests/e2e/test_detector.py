"""BlazePose in the detector environment on real photos and videos (Debian's opencv-doc sample data).

Skipped, with the reason, where ``make install-detector`` was not run or the media are missing
(``apt-get install opencv-doc``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from drpose.errors import UserError
from drpose.inference.blazepose import BLAZEPOSE33_NAMES
from drpose.inference.detector import DEFAULT_VENV, VideoWriter, detect, read_frames

MEDIA = Path("/usr/share/doc/opencv-doc/examples/data")
REPO = Path(__file__).resolve().parents[2]
LM = {name: i for i, name in enumerate(BLAZEPOSE33_NAMES)}

pytestmark = [
    pytest.mark.skipif(not (DEFAULT_VENV / "bin" / "python").is_file(),
                       reason=f"detector environment {DEFAULT_VENV} missing: run `make install-detector`"),
    pytest.mark.skipif(not (MEDIA / "messi5.jpg").is_file(),
                       reason=f"sample media {MEDIA} missing: `apt-get install opencv-doc`"),
]


def midpoint(lm: np.ndarray, a: str, b: str) -> np.ndarray:
    return (lm[LM[a]] + lm[LM[b]]) / 2


def assert_upright_person(lm: np.ndarray, size: tuple[int, int]) -> None:
    """A standing person: every landmark in the image, head above shoulders above hips above knees above ankles."""
    assert np.isfinite(lm).all() and (lm >= -1).all() and (lm[:, 0] <= size[0]).all() and (lm[:, 1] <= size[1]).all()
    ys = [lm[LM["nose"], 1]] + [midpoint(lm, f"left_{j}", f"right_{j}")[1] for j in ("shoulder", "hip", "knee", "ankle")]
    assert ys == sorted(ys), ys


def test_photos_one_upright_person_each():
    for name in ("messi5.jpg", "basketball1.png"):
        det = detect(MEDIA / name, progress=False)
        width, height = Image.open(MEDIA / name).size  # another decoder's idea of the size
        assert det.kind == "image" and len(det) == 1 and det.detected.tolist() == [True]
        assert det.sizes.tolist() == [[width, height]] and np.isnan(det.fps) and det.frame_ids == [name]
        assert_upright_person(det.landmarks[0], (width, height))
        assert ((det.visibility[0] >= 0) & (det.visibility[0] <= 1)).all()


def test_folder_keeps_frames_without_a_person(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    for name in ("basketball1.png", "basketball2.png"):
        (folder / name).write_bytes((MEDIA / name).read_bytes())
    Image.new("RGB", (320, 240), (128, 128, 128)).save(folder / "c_empty.png")  # nobody in it
    (folder / "notes.txt").write_text("not an image: ignored")
    det = detect(folder, progress=False)
    assert det.kind == "folder" and det.frame_ids == ["basketball1.png", "basketball2.png", "c_empty.png"]
    assert det.detected.tolist() == [True, True, False]
    assert np.isnan(det.landmarks[2]).all() and (det.visibility[2] == 0).all()
    assert det.sizes.tolist() == [[640, 480], [640, 480], [320, 240]]


def test_person_box_chooses_the_person(tmp_path):
    left, right = Image.open(MEDIA / "messi5.jpg").convert("RGB"), Image.open(MEDIA / "basketball1.png").convert("RGB")
    right = right.resize((right.width * left.height // right.height, left.height))
    both = Image.new("RGB", (left.width + right.width, left.height))
    both.paste(left, (0, 0))
    both.paste(right, (left.width, 0))
    path = tmp_path / "two_people.png"
    both.save(path)
    for box, inside in (((0, 0, left.width, left.height), lambda x: x < left.width),
                        ((left.width, 0, both.width, both.height), lambda x: x >= left.width)):
        det = detect(path, box=list(box), progress=False)
        assert det.detected.all() and det.sizes.tolist() == [[both.width, both.height]]
        assert inside(det.landmarks[0][:, 0]).all()  # full-frame pixels, all on the chosen person's side


def test_video_one_entry_per_frame_and_the_frame_rate():
    video = MEDIA / "Megamind.avi"
    frames = list(read_frames(video))
    det = detect(video, progress=False)
    assert det.kind == "video" and len(det) == len(frames) == 270 and det.fps == pytest.approx(23.976, abs=1e-3)
    assert det.frame_ids == [str(i) for i in range(270)] and det.sizes.tolist() == [[720, 528]] * 270
    assert frames[0].shape == (528, 720, 3) and frames[0].dtype == np.uint8
    assert det.detected.mean() > 0.5


def vtest_clip(tmp_path: Path, frames: int) -> Path:
    """The first ``frames`` frames of vtest.avi (pedestrians 60-100 px tall in 768 x 576) as an MP4."""
    images = [f for _, f in zip(range(frames), read_frames(MEDIA / "vtest.avi"))]
    clip = tmp_path / "clip.mp4"
    writer = VideoWriter(clip, images[0].shape[1], images[0].shape[0], fps=10.0)
    for f in images:
        writer.write(f)
    writer.close()
    return clip


def test_video_follows_one_small_pedestrian(tmp_path):
    """BlazePose on the whole 768 px frame finds none of vtest's pedestrians in its first 166 frames (mediapipe's
    own tracking, before the Follower); its tiles find them, and the follow crop keeps the same one."""
    det = detect(vtest_clip(tmp_path, 20), progress=False)
    assert det.detected.all()
    lm = det.landmarks
    top_left, bottom_right = lm.min(axis=1), lm.max(axis=1)  # (N, 2)
    size = (bottom_right - top_left).max(axis=1)
    hips = np.array([midpoint(frame, "left_hip", "right_hip") for frame in lm])  # (N, 2)
    assert (size < 120).all()  # a small person, in every frame
    step = np.linalg.norm(np.diff(hips, axis=0), axis=1)
    # a walker moves ~10 px a frame at 10 frames/s (BlazePose's hips jitter by a few); the nearest other
    # pedestrian is over 150 px away: a switch would be a step of 2 person sizes
    assert (step < 0.4 * size[1:]).all(), step
    for frame in lm:
        assert_upright_person(frame, (768, 576))


def test_unreadable_inputs_are_user_errors(tmp_path):
    fake = tmp_path / "clip.avi"
    fake.write_text("no video in here")
    with pytest.raises(UserError, match=str(fake)):
        detect(fake, progress=False)
    broken = tmp_path / "photo.png"
    broken.write_bytes(b"\x89PNG broken")
    with pytest.raises(UserError, match=str(broken)):
        detect(broken, progress=False)
    empty = tmp_path / "empty_folder"
    empty.mkdir()
    with pytest.raises(UserError, match="no image"):
        detect(empty, progress=False)


def predict_cli(tmp_path: Path, ckpt: Path, media: Path) -> tuple[subprocess.CompletedProcess, Path]:
    run = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(REPO / "predict.py"), f"input={media}", f"ckpt_path={ckpt}",
                           "sampler.H=2", "progress=false", f"hydra.run.dir={run}"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc, run


@pytest.mark.slow  # trains a tiny model and runs predict.py end to end
def test_predict_on_a_photo(tmp_path, tiny_refiner_ckpt):
    proc, run = predict_cli(tmp_path, tiny_refiner_ckpt, MEDIA / "basketball1.png")
    with np.load(run / "prediction.npz", allow_pickle=False) as out:
        assert out["pose_3d"].shape == (1, 17, 3) and out["detected"].tolist() == [True]
        assert out["image_size"].tolist() == [[640, 480]] and np.isnan(out["fps"])
        lm, kp = out["landmarks_33"][0], out["keypoints_2d"][0]
        # H36M Hip = midpoint of BlazePose's hips (23, 24); RFoot = right ankle (28); Neck/Nose = nose (0)
        np.testing.assert_allclose(kp[0], (lm[23] + lm[24]) / 2, atol=1e-3)
        np.testing.assert_allclose(kp[[3, 9]], lm[[28, 0]], atol=1e-3)
    overlay = Image.open(run / "prediction_overlay.png")
    assert overlay.size == (480 + 640, 480)  # 4.8 in at 100 dpi: the image panel at the photo's aspect + a square
    log = (run / "predict.log").read_text()
    assert "person found in 1 of 1 frames" in log and "lifter" in log and "refiner" in log


@pytest.mark.slow  # trains a tiny model and runs predict.py end to end
def test_predict_on_a_video(tmp_path, tiny_refiner_ckpt):
    clip = vtest_clip(tmp_path, 12)
    frames = list(read_frames(clip))
    proc, run = predict_cli(tmp_path, tiny_refiner_ckpt, clip)
    with np.load(run / "prediction.npz", allow_pickle=False) as out:
        assert len(out["pose_3d"]) == len(out["valid"]) == len(out["detected"]) == 12  # none dropped
        assert float(out["fps"]) == pytest.approx(10.0) and out["frame_ids"].tolist() == [str(i) for i in range(12)]
        assert not out["valid"][~out["detected"]].any()  # a frame without a person is flagged
        # the pedestrians span ~0.1 of the width: lifted from a virtual crop where they span 0.27 (framing=person)
        found = out["detected"]
        assert found.any() and (out["crop_size"][found, 0] < 0.5 * 768).all()
    rendered = list(read_frames(run / "prediction_overlay.mp4"))  # decoded back by OpenCV
    assert len(rendered) == 12 and rendered[0].shape[1] > frames[0].shape[1]


def test_cut_video_and_cut_photo_say_what_was_not_read(tmp_path, caplog):
    """The issue's two silent cases: vtest.avi cut to 200 KB (6 of its 795 frames decode) and messi5.jpg cut to
    20 KB (OpenCV decodes it half grey)."""
    video = tmp_path / "vtest_200k.avi"
    video.write_bytes((MEDIA / "vtest.avi").read_bytes()[:200_000])
    photo = tmp_path / "messi_20k.jpg"
    photo.write_bytes((MEDIA / "messi5.jpg").read_bytes()[:20_000])
    with caplog.at_level("WARNING", logger="drpose"):
        det = detect(video, progress=False)
        assert len(det) == 6 and det.damaged.tolist() == [False] * 5 + [True]
        assert any("read 6 of 795 frames" in r.getMessage() and str(video) in r.getMessage() for r in caplog.records)
        det = detect(photo, progress=False)
        assert len(det) == 1 and det.damaged.tolist() == [True] and det.sizes.tolist() == [[548, 342]]
        assert any("truncated" in r.getMessage() and str(photo) in r.getMessage() for r in caplog.records)
    empty = tmp_path / "empty.jpg"
    empty.write_bytes(b"")
    with pytest.raises(UserError, match=str(empty)):
        detect(empty, progress=False)


def test_large_photos_are_detected_reduced_in_full_resolution_pixels(tmp_path):
    """messi5.jpg enlarged 5x (PNG, 4.7 MP) and 12x (JPEG, 27 MP, decoded at 1/2 by libjpeg), both above the
    4.2 MP that detection works at: the landmarks, in full-resolution pixels, are the original's times the
    enlargement (within 2 % of the person's size)."""
    small = Image.open(MEDIA / "messi5.jpg").convert("RGB")
    reference = detect(MEDIA / "messi5.jpg", progress=False).landmarks[0]  # (33, 2)
    person = np.ptp(reference, axis=0).max()
    for factor, name in ((5, "big.png"), (12, "bigger.jpg")):
        big = small.resize((small.width * factor, small.height * factor), Image.BICUBIC)
        big.save(tmp_path / name, quality=95)
        det = detect(tmp_path / name, progress=False)
        assert det.sizes.tolist() == [[small.width * factor, small.height * factor]] and det.detected.all()
        error = np.linalg.norm(det.landmarks[0] / factor - reference, axis=1)  # (33,) original pixels
        assert np.median(error) < 0.02 * person, (name, np.median(error), person)
