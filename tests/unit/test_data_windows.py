"""data.window / data.causal: each sample's 2D of T consecutive frames of its own clip and camera, the edge
frame repeated at clip ends, centre frames thinned by data.stride only; T=1 is the single-frame dataset.

Expected windows are derived from the 2D file itself (pixels normalised by X / w * 2 - [1, h / w],
docs/method.md#human36m-data), not from the reader's own rows."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_data_videopose import CLIPS, make_files, module

from drpose.data.mpi3dhp import MPIINF3DHPDataModule
from drpose.data.validation import PoseDataError
from drpose.data.windows import sequence_windows, window_offsets
from drpose.geometry.calibration import load_cameras, packaged_h36m_cameras
from drpose.geometry.skeleton import flip_pose

CAMERAS = load_cameras(packaged_h36m_cameras())
S1_CLIPS = sorted(CLIPS["S1"])  # the reader's clip order: by name


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("h36m_windows")
    _, d2 = make_files(folder)
    return folder, d2


def normalised(d2, action: str, view: int) -> np.ndarray:
    """Every frame of one clip and camera of S1, normalised: (n, 17, 2)."""
    cam = CAMERAS["S1"][view]
    px = np.asarray(d2["S1"][action][view], dtype=np.float64)
    return px / cam.res_w * 2 - np.array([1.0, cam.res_h / cam.res_w])


def all_rows(dm, split: str = "train") -> dict[str, torch.Tensor]:
    ds = dm.dataset(split)
    return ds.__getitems__(list(range(len(ds))))


def test_offsets_and_edge_repetition_by_hand() -> None:
    assert window_offsets(5, False).tolist() == [-2, -1, 0, 1, 2]
    assert window_offsets(5, True).tolist() == [-4, -3, -2, -1, 0]
    assert sequence_windows(4, np.array([0, 3]), 5, False).tolist() == [[0, 0, 0, 1, 2], [1, 2, 3, 3, 3]]
    assert sequence_windows(4, np.array([0, 3]), 3, True).tolist() == [[0, 0, 0], [1, 2, 3]]


@pytest.mark.parametrize("causal", [False, True])
def test_windows_are_the_files_frames_of_the_same_clip_and_camera(files, causal) -> None:
    folder, d2 = files
    rows = all_rows(module(folder, window=5, causal=causal, flip_train=False))
    assert rows["pose_2d_window"].shape == (len(rows["frame"]), 5, 17, 2)
    offsets = np.arange(-4, 1) if causal else np.arange(-2, 3)
    for i in range(len(rows["frame"])):
        c, v, f = (int(rows[k][i]) for k in ("clip", "view", "frame"))
        frames = normalised(d2, S1_CLIPS[c], v)  # this clip and camera only
        want = frames[np.clip(f + offsets, 0, len(frames) - 1)]  # the edge frame repeats
        np.testing.assert_allclose(rows["pose_2d_window"][i].numpy(), want, atol=2e-6)
        own = 4 if causal else 2
        torch.testing.assert_close(rows["pose_2d_window"][i, own], rows["pose_2d"][i])  # the sample's own frame


def test_first_and_last_frames_repeat_the_edge(files) -> None:
    folder, _ = files
    rows = all_rows(module(folder, window=5, flip_train=False))
    first = (rows["clip"] == 0) & (rows["view"] == 0)
    w = rows["pose_2d_window"][first]  # (n, 5, 17, 2) of clip 0, camera 0, in frame order
    torch.testing.assert_close(w[0, 0], w[0, 2])
    torch.testing.assert_close(w[0, 1], w[0, 2])
    torch.testing.assert_close(w[-1, 4], w[-1, 2])
    torch.testing.assert_close(w[-1, 3], w[-1, 2])
    torch.testing.assert_close(w[1, 2], w[0, 3])  # inside the clip: the next frame


def test_causal_window_holds_no_future_frame(files, tmp_path) -> None:
    """Changing every frame after frame 5 of a clip leaves frame 5's causal window unchanged."""
    folder, d2 = files
    before = all_rows(module(folder, window=9, causal=True, flip_train=False))
    changed = tmp_path / "changed"
    clips = {s: dict(a) for s, a in CLIPS.items()}
    _, d2_new = make_files(changed, clips)
    for view in range(4):
        d2_new["S1"]["Directions"][view][6:] += 50.0  # pixels of frames 6.. of clip 0
    np.savez(changed / "data_2d_h36m_cpn_ft_h36m_dbb.npz", positions_2d=d2_new)
    after = all_rows(module(changed, window=9, causal=True, flip_train=False))
    at = (before["clip"] == 0) & (before["frame"] <= 5)
    torch.testing.assert_close(after["pose_2d_window"][at], before["pose_2d_window"][at])
    later = (before["clip"] == 0) & (before["frame"] == 6)
    assert not torch.allclose(after["pose_2d_window"][later], before["pose_2d_window"][later])


def test_stride_thins_the_centres_not_the_window(files) -> None:
    folder, d2 = files
    rows = all_rows(module(folder, window=3, stride=4, flip_train=False))
    assert set(rows["frame"].tolist()) == {0, 4, 8}  # clips of 8..12 frames, every 4th centre
    i = int(torch.nonzero((rows["clip"] == 0) & (rows["view"] == 1) & (rows["frame"] == 4))[0])
    want = normalised(d2, S1_CLIPS[0], 1)[[3, 4, 5]]  # consecutive frames at the file's rate
    np.testing.assert_allclose(rows["pose_2d_window"][i].numpy(), want, atol=2e-6)


def test_flipped_rows_get_mirrored_windows(files) -> None:
    folder, _ = files
    ds = module(folder, window=3).dataset("train")
    n = ds.n
    a, b = ds.__getitems__([0, 7]), ds.__getitems__([n, n + 7])  # rows and their mirrored copies
    torch.testing.assert_close(b["pose_2d_window"], flip_pose(a["pose_2d_window"]))
    torch.testing.assert_close(ds[n + 7]["pose_2d_window"], b["pose_2d_window"][1])


def test_limit_keeps_whole_windows(files) -> None:
    folder, _ = files
    full = all_rows(module(folder, window=3, flip_train=False))
    few = all_rows(module(folder, window=3, flip_train=False, limit=10))
    for i in range(10):
        j = int(torch.nonzero((full["clip"] == few["clip"][i]) & (full["view"] == few["view"][i])
                              & (full["frame"] == few["frame"][i]))[0])
        torch.testing.assert_close(few["pose_2d_window"][i], full["pose_2d_window"][j])


def test_window_one_is_the_single_frame_dataset(files) -> None:
    folder, _ = files
    plain, windowed = all_rows(module(folder)), all_rows(module(folder, window=3))
    assert "pose_2d_window" not in plain and set(windowed) - set(plain) == {"pose_2d_window"}
    for key, value in plain.items():  # every key of today's batches, unchanged by a window
        torch.testing.assert_close(windowed[key], value, rtol=0, atol=0)
    # clip / view / frame number the rows as the reader orders them: clip, camera, frame
    first = 4 * CLIPS["S1"][S1_CLIPS[0]]
    assert plain["clip"][:first].eq(0).all() and plain["clip"][first] == 1
    assert plain["frame"][: CLIPS["S1"][S1_CLIPS[0]]].tolist() == list(range(CLIPS["S1"][S1_CLIPS[0]]))


def test_bad_windows_are_refused(files, tmp_path) -> None:
    folder, _ = files
    for bad in (2, 0, -3, 1.5, True):
        with pytest.raises(PoseDataError, match="data.window: expected a positive odd number"):
            module(folder, window=bad)
    with pytest.raises(PoseDataError, match="data.causal: expected true or false"):
        module(folder, window=3, causal="yes")
    with pytest.raises(PoseDataError, match="data.window=3: MPIINF3DHPDataModule has no clips"):
        MPIINF3DHPDataModule(root=tmp_path, window=3)


def test_cache_predictions_gets_the_windows_a_slice_at_a_time(files) -> None:
    folder, _ = files
    dm = module(folder, window=3)
    calls = []

    def predict(rows):
        calls.append(rows)
        first = rows[0:2]  # a slice of rows' windows, as predict_dataset takes them
        assert first.shape == (2, 3, 17, 2)
        n = len(rows)
        return {"initial": (torch.zeros(n, 17, 3), torch.ones(n, 17, 3))}

    dm.cache_predictions(predict, splits=("train",), inputs="pose_2d_window")
    train = dm.dataset("train")
    assert len(calls) == 1 and len(calls[0]) == train.n  # the recorded rows only
    torch.testing.assert_close(calls[0][0:train.n], train.__getitems__(list(range(train.n)))["pose_2d_window"])
    assert train.tensors["initial"][train.n:].eq(1).all()  # mirrored rows: the second value
    with pytest.raises(PoseDataError, match="set data.window"):
        module(folder).cache_predictions(predict, splits=("train",), inputs="pose_2d_window")


def test_synthetic_data_takes_windows(tmp_path) -> None:
    from drpose.data.synthetic import SyntheticDataModule

    dm = SyntheticDataModule(cache_dir=tmp_path, camera_file=packaged_h36m_cameras(), window=5, causal=True,
                             train_clips=1, val_clips=1, test_clips=1)
    rows = all_rows(dm, "test")
    assert rows["pose_2d_window"].shape[1:] == (5, 17, 2)
    torch.testing.assert_close(rows["pose_2d_window"][:, -1], rows["pose_2d"])  # causal: own frame last
    assert rows["frame"].min() == 0 and (rows["view"] >= 0).all()


def test_run_windows_and_frame_windows_refuse_bad_shapes() -> None:
    from drpose.data.windows import FrameWindows, run_windows

    with pytest.raises(ValueError, match=r"one run id per frame \(N,\), got shape \(2, 2\)"):
        run_windows(np.zeros((2, 2)), 3, False)
    assert run_windows(np.zeros(0), 5, True).shape == (0, 5)  # no frames: no windows, each of 5 frames
    with pytest.raises(ValueError, match=r"expected frames_2d \(M, J, 2\) and rows \(N, T\)"):
        FrameWindows(np.zeros((4, 17, 2)), np.zeros(3, np.int64), False)
    with pytest.raises(ValueError, match="a window row points outside frames_2d"):
        FrameWindows(np.zeros((4, 17, 2)), np.array([[2, 3, 4]]), False)
