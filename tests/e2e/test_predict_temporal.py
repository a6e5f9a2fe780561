"""predict.py with a temporal checkpoint (a tiny TCN, receptive field 9, and a refiner conditioned on the same
9-frame windows, as experiment=cmu_temporal): one output entry per input frame,
windows that restart at a gap of absent frames, the same numbers as an offline evaluation of the same
windows, and with causal=true no output frame that changes when a later frame's 2D does."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

from drpose.errors import UserError

from conftest import TINY, compose

N = 20
WIDTH, HEIGHT = 640, 480


def train_tcn(tmp_path_factory, causal: bool):
    from drpose.cli.train import train

    tmp = tmp_path_factory.mktemp(f"tcn_{'causal' if causal else 'centred'}")
    temporal = ["predictor=tcn", "predictor.channels=16", "predictor.filter_widths=[3,3]", "data.window=9",
                f"data.causal={str(causal).lower()}", "refiner=sgct", "refiner.num_layers=1", "refiner.window=9",
                "threads=1"]
    return train(compose("train", tmp, [*TINY, *temporal]))["checkpoint"]


@pytest.fixture(scope="module")
def causal_tcn(tmp_path_factory):
    return train_tcn(tmp_path_factory, causal=True)


@pytest.fixture(scope="module")
def centred_tcn(tmp_path_factory):
    return train_tcn(tmp_path_factory, causal=False)


def sequence(n: int = N, unseen: bool = False):
    """A small person (about 60 x 120 px in 640 x 480: framing=person crops) walking right and changing size;
    joint 13 is missing in frames 8-11 (filled from frame 12 when the fill may look ahead), frames 5-6 have
    no person (``unseen``: joint 2 is missing in frames 0-1 too): (N, 17, 2) pixels (NaN where missing) and
    (N, 17) confidences."""
    rng = np.random.default_rng(0)
    base = np.stack([rng.uniform(-30, 30, 17), rng.uniform(-60, 60, 17)], axis=-1)  # (17, 2)
    scale = 1.0 + 0.3 * np.sin(np.arange(n) / 3.0)  # (N,)
    xy = base[None] * scale[:, None, None] + np.stack([300 + 3.0 * np.arange(n), np.full(n, 240.0)], -1)[:, None]
    xy += rng.normal(0, 1.0, xy.shape)  # (N, 17, 2)
    conf = np.full((n, 17), 0.9)
    conf[8:12, 13] = 0.0
    conf[5:7] = 0.0
    if unseen:
        conf[:2, 2] = 0.0
    xy[conf == 0] = np.nan
    return xy, conf


def run(tmp_path, ckpt, xy, conf, *extra):
    from drpose.cli.predict import predict

    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / "kp.npz"
    np.savez(path, keypoints=np.concatenate([xy, conf[..., None]], -1), layout="h36m17", width=WIDTH, height=HEIGHT)
    cfg = compose("predict", tmp_path, [f"input={path}", f"ckpt_path={ckpt}", "sampler.H=2", "sampler.K=2",
                                        "progress=false", "figure=false", "threads=1", *extra])
    return predict(cfg)[0]


def later_frame_changed(xy, conf, k: int):
    """Frame k's 2D moved and enlarged (k = 12: the frame after joint 13's gap 8-11)."""
    xy, conf = xy.copy(), conf.copy()
    centre = np.nanmean(xy[k], axis=0)
    xy[k] = centre + 2.5 * (xy[k] - centre) + [40.0, -25.0]
    return xy, conf


EARLIER = ("pose_3d", "initial", "hypotheses", "root", "valid", "missing", "crop_origin", "crop_size")


CAUSAL_ONE_EURO = {"method": "one_euro", "params": {"min_cutoff": 1.0, "beta": 0.5}, "causal": True, "fps": 25.0}
CENTRED_SAVGOL = {"method": "savgol", "params": {"window": 5, "order": 2}, "causal": False, "fps": 25.0}


def with_smoother(tmp_path, ckpt, choice):
    """A copy of the checkpoint with ``choice`` stored beside it as the validation-chosen smoother (smooth=val)."""
    from drpose.checkpoints.smooth_sidecar import store_smooth_choice
    from drpose.checkpoints.stored import read_checkpoint

    copy = tmp_path / "model" / "refiner.ckpt"
    copy.parent.mkdir(parents=True)
    shutil.copy(ckpt, copy)
    store_smooth_choice(copy, read_checkpoint(copy).state_dict, {**choice, "split": "val"})
    return copy


@pytest.mark.parametrize("model", ["causal_tcn", "single_frame"])
def test_causal_outputs_never_read_a_later_frame(tmp_path, request, model):
    """Frame 12's 2D changes: frames 0-11 keep every output (the centred fill would take joint 13 of frames
    8-11 from frame 12, the centred 25-frame median of the framing would see it from frame 0 on)."""
    if model == "causal_tcn":
        ckpt, extra = with_smoother(tmp_path, request.getfixturevalue("causal_tcn"), CAUSAL_ONE_EURO), ["smooth=val"]
    else:
        ckpt, extra = request.getfixturevalue("tiny_refiner_ckpt"), ["causal=true"]
    xy, conf = sequence()
    k = 12
    a = run(tmp_path / "a", ckpt, xy, conf, *extra)
    b = run(tmp_path / "b", ckpt, *later_frame_changed(xy, conf, k), *extra)
    keys = EARLIER + (("pose_3d_smoothed",) if extra == ["smooth=val"] else ())
    for key in keys:
        assert a[key].shape[0] == N, key
        np.testing.assert_allclose(b[key][:k], a[key][:k], atol=1e-4, rtol=0, err_msg=key)
    assert np.abs(b["initial"][k] - a["initial"][k]).max() > 1.0  # the change itself is seen
    if model == "causal_tcn":
        assert np.abs(b["pose_3d_smoothed"][k] - a["pose_3d_smoothed"][k]).max() > 0.1


def test_the_centred_fill_and_framing_would_read_later_frames(tmp_path, tiny_refiner_ckpt):
    """The same change without causal=true reaches earlier frames: the test above tests something."""
    xy, conf = sequence()
    a = run(tmp_path / "a", tiny_refiner_ckpt, xy, conf)
    b = run(tmp_path / "b", tiny_refiner_ckpt, *later_frame_changed(xy, conf, 12))
    assert np.abs(b["crop_size"][:12] - a["crop_size"][:12]).max() > 1.0  # the centred median
    assert np.abs(b["initial"][8:12] - a["initial"][8:12]).max() > 1e-3  # joint 13 interpolated from frame 12


def offline_windows(x: np.ndarray, present: np.ndarray, window: int, causal: bool) -> np.ndarray:
    """Training's windows (drpose.data.windows.sequence_windows) per run of frames with the same ``present``
    (N,): (N, T, 17, 2)."""
    from drpose.data.windows import sequence_windows

    out = []
    edges = [0] + [i for i in range(1, len(x)) if present[i] != present[i - 1]] + [len(x)]
    for a, b in zip(edges[:-1], edges[1:]):
        out.append(x[a:b][sequence_windows(b - a, np.arange(b - a), window, causal)])
    return np.concatenate(out)


@pytest.mark.parametrize("causal", [True, False])
def test_predict_equals_an_offline_evaluation_of_the_same_windows(tmp_path, causal_tcn, centred_tcn, causal):
    """framing=image: the model's 2D is the filled keypoints normalised by the image (docs/keypoints.md); the
    windows are training's, one clip per run of frames with or without the person (restart at the gap 5-6;
    causal: the frames 0-1 before joint 2 is first seen are a gap too)."""
    from drpose.inference import fill_missing, normalize_for_model
    from drpose.lit.loading import load_drpose
    from drpose.settings import SamplerSettings

    ckpt = causal_tcn if causal else centred_tcn
    xy, conf = sequence(unseen=True)
    out = run(tmp_path, ckpt, xy, conf, "framing=image")
    filled = fill_missing(np.nan_to_num(xy), conf, causal=causal)
    x = normalize_for_model(filled.xy, WIDTH, HEIGHT)  # (N, 17, 2)
    module, _ = load_drpose(ckpt)
    assert module.predictor.receptive_field == 9 and module.predictor.causal == causal
    assert module.refiner.window == 9 and module.refiner.causal == causal
    present = ~filled.missing.all(axis=1) & (np.arange(N) >= 2 if causal else True)  # (N,)
    windows = torch.as_tensor(offline_windows(x, present, 9, causal))  # (N, 9, 17, 2)
    with torch.no_grad():
        pred = module.conditioning(windows)
        batch = {"pose_2d": torch.as_tensor(x), "pose_2d_window": windows, "index": torch.arange(N)}
        kw = SamplerSettings(H=2, K=2).refine_kwargs()
        hyps, _ = module.hypotheses(batch, pred.y_bar, pred.y_bar_flipped, **kw)  # (N, 2, 17, 3)
    np.testing.assert_allclose(out["initial"], pred.initial.numpy() * 1000, atol=1e-3)
    np.testing.assert_allclose(out["hypotheses"], hyps.numpy() * 1000, atol=1e-3)
    assert out["valid"].tolist() == [i not in ((0, 1, 5, 6) if causal else (5, 6)) for i in range(N)]


def test_centred_windows_restart_at_a_gap_and_keep_every_frame(tmp_path, centred_tcn):
    """Frames after the gap 5-6 change: the frames before it keep their windows (they never reach across),
    while the centred window of frame 9 sees frame 13."""
    xy, conf = sequence()
    a = run(tmp_path / "a", centred_tcn, xy, conf, "framing=image")
    xy2 = xy.copy()
    xy2[7:] += np.random.default_rng(1).normal(0, 15.0, xy2[7:].shape)
    b = run(tmp_path / "b", centred_tcn, xy2, conf, "framing=image")
    for key in ("pose_3d", "initial", "hypotheses", "root"):
        assert a[key].shape[0] == N
        np.testing.assert_allclose(b[key][:5], a[key][:5], atol=1e-4, rtol=0, err_msg=key)
    xy3 = xy.copy()
    xy3[13] += 20.0
    c = run(tmp_path / "c", centred_tcn, xy3, conf, "framing=image")
    assert np.abs(c["initial"][9] - a["initial"][9]).max() > 1e-3  # 13 = 9 + RF // 2: inside the window
    np.testing.assert_allclose(c["initial"][:9], a["initial"][:9], atol=1e-4)  # 13 - 4 = 9: first reached


def test_short_sequence_and_causal_option_mistakes(tmp_path, causal_tcn, centred_tcn):
    xy, conf = sequence(3)  # shorter than the receptive field: the edge frames repeat
    assert run(tmp_path / "short", centred_tcn, xy, conf)["pose_3d"].shape == (3, 17, 3)
    with pytest.raises(UserError, match="causal=true: .* has a centred temporal predictor"):
        run(tmp_path / "a", centred_tcn, xy, conf, "causal=true")
    with pytest.raises(UserError, match="causal=false: .* has a causal temporal predictor"):
        run(tmp_path / "b", causal_tcn, xy, conf, "causal=false")
    centred_smoother = with_smoother(tmp_path, causal_tcn, CENTRED_SAVGOL)
    with pytest.raises(UserError, match=r"smooth=val with causal=true: the stored smoother \(savgol\)"):
        run(tmp_path / "c", centred_smoother, xy, conf, "smooth=val")


def test_a_causal_mismatch_fails_before_the_detector(tmp_path, causal_tcn):
    """A video with causal=false on a causal checkpoint: the checkpoint's error, not the detector's (here
    the detector environment is missing, which would fail as soon as detection started)."""
    from drpose.cli.predict import predict

    video = tmp_path / "clip.mp4"
    video.write_bytes(b"never decoded")
    cfg = compose("predict", tmp_path, [f"input={video}", f"ckpt_path={causal_tcn}", "causal=false",
                                        f"detector.python={tmp_path / 'no-env' / 'bin' / 'python'}"])
    with pytest.raises(UserError, match="causal=false: .* has a causal temporal predictor"):
        predict(cfg)


def test_export_refuses_a_checkpoint_that_reads_windows(tmp_path, causal_tcn):
    from drpose.export.cli import export

    with pytest.raises(UserError, match="its predictor reads windows of frames and its refiner reads windows of "
                                        "frames; the exported graphs take one frame's 2D"):
        export(compose("export", tmp_path, [f"ckpt_path={causal_tcn}", f"out_dir={tmp_path / 'onnx'}"]))
    assert not (tmp_path / "onnx").exists()
