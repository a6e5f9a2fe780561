"""sampler.noise=sequence: every frame of one (clip, camera) sequence starts its hypotheses from the same
noise, so frames with the same inputs get the same refined poses (no jitter from the sampler), while
different sequences still draw their own; sampler.noise=frame (the default, the paper) draws per frame."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import compose


def test_noise_ids_by_frame_and_by_sequence() -> None:
    from drpose.lit.drpose_module import noise_ids

    batch = {"index": torch.tensor([7, 8, 9]), "clip": torch.tensor([0, 2, 2]), "view": torch.tensor([1, 3, 3])}
    assert noise_ids(batch, "frame").tolist() == [7, 8, 9]
    assert noise_ids(batch, "sequence").tolist() == [1, 2 * 65536 + 3, 2 * 65536 + 3]  # clip * 2^16 + camera
    with pytest.raises(ValueError, match="'sequence' with the batch's clip and view"):
        noise_ids({"index": batch["index"]}, "sequence")
    with pytest.raises(ValueError, match="expected 'frame'"):
        noise_ids(batch, "clip")


def test_frames_with_the_same_inputs_get_the_same_hypotheses_only_within_a_sequence(tiny_refiner_ckpt) -> None:
    from drpose.lit.loading import load_drpose

    module, _ = load_drpose(tiny_refiner_ckpt)
    module.eval()
    torch.manual_seed(0)
    x = torch.randn(1, 17, 2).repeat(4, 1, 1) * 0.3  # (4, 17, 2): one 2D pose, four frames
    pred = module.conditioning(x)
    batch = {"pose_2d": x, "index": torch.arange(4), "clip": torch.tensor([0, 0, 0, 1]),
             "view": torch.tensor([0, 0, 0, 0])}  # frames 0-2 one sequence, frame 3 another clip

    def hyps(noise: str) -> torch.Tensor:
        return module.hypotheses(batch, pred.y_bar, pred.y_bar_flipped, H=3, K=2, noise=noise)[0]

    seq, frame = hyps("sequence"), hyps("frame")  # (4, 3, 17, 3) each
    # equal up to float rounding (a row's GEMM sums depend on its place in the batch): 1e-6 m = 1 micrometre
    torch.testing.assert_close(seq[1], seq[0], rtol=0, atol=1e-6)
    torch.testing.assert_close(seq[2], seq[0], rtol=0, atol=1e-6)
    assert (seq[3] - seq[0]).abs().max() > 1e-3  # another sequence: its own noise
    assert (frame[1] - frame[0]).abs().max() > 1e-3  # by frame: every frame its own noise
    # sequence (clip 0, camera 0) has id 0, the id of frame 0: the same draw
    torch.testing.assert_close(seq[0], frame[0], rtol=0, atol=1e-6)
    assert (seq[0, 0] - seq[0, 1]).abs().max() > 1e-3  # the hypotheses of one frame still differ


def test_predict_with_sequence_noise_gives_a_still_person_still_poses(tmp_path, tiny_refiner_ckpt) -> None:
    """A keypoint file of 6 identical frames: with sampler.noise=sequence every frame's refined pose is the
    same; with the default each frame draws its own noise and the poses differ."""
    from drpose.cli.predict import predict

    rng = np.random.default_rng(0)
    xy = np.stack([rng.uniform(250, 390, 17), rng.uniform(100, 380, 17)], axis=-1)  # (17, 2) pixels
    kp = np.concatenate([np.repeat(xy[None], 6, 0), np.full((6, 17, 1), 0.9)], -1)  # (6, 17, 3)
    path = tmp_path / "kp.npz"
    np.savez(path, keypoints=kp, layout="h36m17", width=640, height=480)
    out = {}
    for noise in ("sequence", "frame"):
        cfg = compose("predict", tmp_path / noise, [f"input={path}", f"ckpt_path={tiny_refiner_ckpt}", "sampler.H=2",
                                                    "sampler.K=2", f"sampler.noise={noise}", "progress=false",
                                                    "figure=false", "threads=1"])
        out[noise] = predict(cfg)[0]["pose_3d"]  # (6, 17, 3)
    still = np.abs(np.diff(out["sequence"], axis=0)).max()  # mm
    assert still < 1e-3 and np.abs(np.diff(out["frame"], axis=0)).max() > 1.0
    np.testing.assert_allclose(out["sequence"][0], out["frame"][0], atol=1e-3)  # id 0 both ways


def test_eval_with_sequence_noise(tmp_path, tiny_refiner_ckpt) -> None:
    """eval.py sampler.noise=sequence on the synthetic test clips: the batches carry clip and view; the
    predictor's figures are the default's, the refined ones come from other noise."""
    from drpose.cli.eval import evaluate

    base = [f"ckpt_path={tiny_refiner_ckpt}", "sampler.H=2", "sampler.K=2", "logger=none",
            "trainer.enable_progress_bar=false", "eval.figures=0"]
    frame = evaluate(compose("eval", tmp_path / "f", base))
    seq = evaluate(compose("eval", tmp_path / "s", [*base, "sampler.noise=sequence"]))
    assert seq["initial/mpjpe"] == frame["initial/mpjpe"]
    assert np.isfinite(seq["p_agg/mpjpe"]) and seq["p_agg/mpjpe"] != frame["p_agg/mpjpe"]
