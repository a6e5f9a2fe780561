"""Hypothesis reduction (docs/method.md#reductions-and-metrics) against constructed cases and invariants."""

from __future__ import annotations

import math

import pytest
import torch

from drpose.diffusion import aggregate_jpma, average, oracle_best_joint, oracle_best_pose
from drpose.evaluation.evaluator import REDUCERS
from drpose.geometry.calibration import load_cameras, packaged_h36m_cameras
from drpose.geometry.cameras import project_to_2d


def rand(*shape: int, seed: int) -> torch.Tensor:
    return torch.randn(*shape, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


def pinhole(f: float) -> torch.Tensor:
    """Camera vector [fx, fy, cx, cy, k1, k2, k3, p1, p2] without distortion: u = f X / Z."""
    return torch.tensor([f, f, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=torch.float64)


def test_average_by_hand():
    hyps = torch.zeros(1, 2, 17, 3, dtype=torch.float64)
    hyps[0, 0, 3] = torch.tensor([1.0, 2.0, 3.0])
    hyps[0, 1, 3] = torch.tensor([3.0, -2.0, 0.0])
    out = average(hyps)
    assert out.shape == (1, 17, 3)
    assert out[0, 3].tolist() == [2.0, 0.0, 1.5] and out[0, :3].abs().sum() == 0


def test_jpma_picks_the_nearest_reprojection_joint_by_joint():
    """Pinhole camera, root at depth 4 m: per joint, x_2d is hypothesis k_j's projection plus a small offset."""
    B, H, J = 2, 3, 17
    hyps = 0.2 * rand(B, H, J, 3, seed=0)
    root = torch.tensor([[0.1, -0.2, 4.0], [-0.3, 0.0, 5.0]], dtype=torch.float64)
    f = 1.1
    camera = pinhole(f).expand(B, 9)
    absolute = hyps + root[:, None, None]  # (B, H, J, 3)
    proj = f * absolute[..., :2] / absolute[..., 2:]  # hand-written pinhole, (B, H, J, 2)
    choice = torch.tensor([[j % H for j in range(J)], [(2 * j + 1) % H for j in range(J)]])  # (B, J)
    # Move every non-chosen hypothesis' joint far from the input in 2D by pushing it sideways in 3D.
    x_2d = torch.empty(B, J, 2, dtype=torch.float64)
    for b in range(B):
        for j in range(J):
            k = choice[b, j].item()
            x_2d[b, j] = proj[b, k, j] + 1e-4
            for other in range(H):
                if other != k:
                    shift = 0.3 * (1 + other)  # metres sideways: reprojection ~f*0.3/4 away
                    hyps[b, other, j, 0] = hyps[b, k, j, 0] + shift
                    hyps[b, other, j, 1:] = hyps[b, k, j, 1:]
    out = aggregate_jpma(hyps, x_2d, root, camera)
    expect = torch.stack([hyps[b, choice[b], torch.arange(J)] for b in range(B)])  # (B, J, 3)
    assert torch.equal(out, expect)


def test_jpma_uses_the_root_and_the_full_camera_model():
    """With a real (distorted) Human3.6M camera, the exact reprojection of hypothesis k is chosen; the same
    root-relative hypotheses without the right root would choose differently."""
    cam = torch.from_numpy(load_cameras(packaged_h36m_cameras())["S9"][0].intrinsic_vector()).double()
    B, H, J = 4, 5, 17
    hyps = 0.25 * rand(B, H, J, 3, seed=1)
    root = torch.tensor([[0.0, 0.0, 4.5]], dtype=torch.float64).expand(B, 3)
    camera = cam.expand(B, 9)
    choice = torch.randint(0, H, (B, J), generator=torch.Generator().manual_seed(2))
    target = hyps.gather(1, choice[:, None, :, None].expand(B, 1, J, 3)).squeeze(1)  # (B, J, 3)
    x_2d = project_to_2d(target + root[:, None], camera)  # (B, J, 2)
    assert torch.equal(aggregate_jpma(hyps, x_2d, root, camera), target)
    wrong_root = root + torch.tensor([1.5, 0.0, -2.0], dtype=torch.float64)
    assert not torch.equal(aggregate_jpma(hyps, x_2d, wrong_root, camera), target)


def test_oracle_best_pose_by_hand():
    target = torch.zeros(1, 17, 3, dtype=torch.float64)
    hyps = torch.zeros(1, 3, 17, 3, dtype=torch.float64)
    hyps[0, 0, :, 0] = 0.1  # MPJPE 0.1
    hyps[0, 1, 0, 0] = 1.0  # one joint off by 1: MPJPE 1/17 ~ 0.059, the best pose
    hyps[0, 2, :, 2] = -0.2  # MPJPE 0.2
    assert torch.equal(oracle_best_pose(hyps, target), hyps[:, 1])


def test_oracle_best_joint_by_hand():
    target = torch.zeros(1, 17, 3, dtype=torch.float64)
    hyps = torch.ones(1, 2, 17, 3, dtype=torch.float64)
    hyps[0, 0, :8] = 0.5  # hypothesis 0 nearer on joints 0..7
    hyps[0, 1, 8:] = -0.25  # hypothesis 1 nearer on joints 8..16
    out = oracle_best_joint(hyps, target)
    assert torch.equal(out[0, :8], hyps[0, 0, :8]) and torch.equal(out[0, 8:], hyps[0, 1, 8:])


def test_oracles_never_worse_than_any_hypothesis():
    hyps, target = rand(50, 7, 17, 3, seed=3), rand(50, 17, 3, seed=4)
    err_h = torch.linalg.norm(hyps - target[:, None], dim=-1)  # (B, H, J)
    mpjpe_h = err_h.mean(-1)  # (B, H)
    p_best = torch.linalg.norm(oracle_best_pose(hyps, target) - target, dim=-1)  # (B, J)
    j_best = torch.linalg.norm(oracle_best_joint(hyps, target) - target, dim=-1)  # (B, J)
    assert torch.all(p_best.mean(-1)[:, None] <= mpjpe_h)
    torch.testing.assert_close(p_best.mean(-1), mpjpe_h.min(1).values, rtol=0, atol=0)
    assert torch.all(j_best[:, None] <= err_h)
    assert torch.all(j_best.mean(-1) <= p_best.mean(-1))
    assert torch.all(torch.linalg.norm(average(hyps) - target, dim=-1).mean(-1) <= mpjpe_h.mean(1) + 1e-12)


def test_evaluator_reducers_dispatch_to_the_reductions():
    hyps, target = rand(2, 3, 17, 3, seed=5), rand(2, 17, 3, seed=6)
    batch = {"pose_3d": target, "pose_2d": rand(2, 17, 2, seed=7), "root": torch.tensor([[0, 0, 5.0]] * 2,
             dtype=torch.float64), "camera": pinhole(1.0).expand(2, 9)}
    assert torch.equal(REDUCERS["oracle_j_best"](hyps, batch), oracle_best_joint(hyps, target))
    assert torch.equal(REDUCERS["oracle_p_best"](hyps, batch), oracle_best_pose(hyps, target))
    assert torch.equal(REDUCERS["p_agg"](hyps, batch), average(hyps))
    expected = aggregate_jpma(hyps, batch["pose_2d"], batch["root"], batch["camera"])
    assert torch.equal(REDUCERS["j_agg"](hyps, batch), expected)


def test_shape_errors():
    hyps = rand(2, 3, 17, 3, seed=8)
    with pytest.raises(ValueError, match=r"average: hyps must have shape \(B, H, J, 3\), got \(2, 17, 3\)"):
        average(hyps[:, 0])
    with pytest.raises(ValueError, match=r"target must have shape \(2, 17, 3\) to match hyps, got \(2, 16, 3\)"):
        oracle_best_pose(hyps, rand(2, 16, 3, seed=9))
    with pytest.raises(ValueError, match=r"aggregate_jpma: camera must have shape \(2, 9\) to match hyps"):
        aggregate_jpma(hyps, rand(2, 17, 2, seed=0), rand(2, 3, seed=1), rand(2, 8, seed=2))


def test_evaluator_smoothness_keys_against_a_hand_computation():
    """Two clips of 4 frames, one camera: the prediction is the truth plus a constant offset per clip, except
    one frame of clip 0 moved by 3 mm on one joint. Velocity error terms (per joint, per frame pair) are then
    3 mm on that joint for the two pairs around it; MPJVE (frame-wise) = 2 * 3 / (6 pairs * 17 joints)."""
    from drpose.evaluation.evaluator import PoseEvaluator

    n, j = 8, 17
    target = torch.randn(n, j, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0)).float()
    pred = target + 0.01  # a constant offset: no velocity error
    pred[1, 5, 0] += 0.003  # 3 mm on joint 5 of frame 1 of clip 0
    batch = {"pose_3d": target, "action": torch.zeros(n, dtype=torch.int64), "index": torch.arange(n),
             "clip": torch.tensor([0] * 4 + [1] * 4), "view": torch.zeros(n, dtype=torch.int64),
             "frame": torch.tensor([0, 1, 2, 3] * 2)}
    ev = PoseEvaluator(["walk"], modes=())
    ev.update(batch, pred, None)
    flat, _ = ev.compute()
    assert flat["initial/mpjve_framewise"] == pytest.approx(2 * 3.0 / (6 * j), abs=1e-4)  # float32 poses
    # Acceleration x(t-1) - 2 x(t) + x(t+1): the triple centred on frame 1 sees -2 * 3 mm, the one starting at
    # it 3 mm; 2 triples per clip, so (6 + 3) / (4 triples * 17 joints).
    assert flat["initial/accel_error_framewise"] == pytest.approx((6.0 + 3.0) / (4 * j), abs=1e-4)
    assert "smoothness_note" not in flat
    gap = {**batch, "frame": torch.tensor([0, 1, 2, 4] * 2)}  # a missing frame: NaN and the reason
    ev = PoseEvaluator(["walk"], modes=())
    ev.update(gap, pred, None)
    flat, _ = ev.compute()
    assert math.isnan(flat["initial/mpjve"]) and "not consecutive" in flat["smoothness_note"]
