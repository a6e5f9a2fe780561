"""Metrics against hand-computed values and an independent Procrustes (scipy Kabsch + closed-form scale)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation
from torch.utils.data import DistributedSampler

from drpose.metrics import (
    JOINT_WEIGHTS,
    PCK_JOINTS,
    PCKMetric,
    PoseErrorMetric,
    auc,
    distributed_padding_mask,
    mpjpe,
    mpjpe_loss,
    p_mpjpe,
    pck,
    per_joint_error,
    weighted_mpjpe,
)


def ref_p_mpjpe(pred: np.ndarray, target: np.ndarray) -> float:
    """Independent P-MPJPE of one pose (J, 3): scipy's proper-rotation fit, then the least-squares scale."""
    x0 = target - target.mean(0)
    y0 = pred - pred.mean(0)
    rot, _ = Rotation.align_vectors(x0, y0)  # best proper rotation with rot.apply(y0) ~ x0
    ry = rot.apply(y0)
    s = (x0 * ry).sum() / (y0 * y0).sum()
    return float(np.linalg.norm(s * ry - x0, axis=1).mean())


def random_poses(n: int, seed: int = 0, dtype=torch.float64) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(n, 17, 3, generator=g, dtype=dtype) * 0.3  # (n, 17, 3) metres-ish


def mirror_x(pose: torch.Tensor) -> torch.Tensor:
    out = pose.clone()
    out[..., 0] = -out[..., 0]
    return out


# ---------------------------------------------------------------- functional: MPJPE / P-MPJPE


def test_mpjpe_three_four_five_offset() -> None:
    target = random_poses(6).reshape(2, 3, 17, 3)
    pred = target + torch.tensor([3.0, 4.0, 0.0], dtype=torch.float64)
    err = mpjpe(pred, target)
    assert err.shape == (2, 3)
    torch.testing.assert_close(err, torch.full((2, 3), 5.0, dtype=torch.float64))


def test_mpjpe_and_per_joint_error_mixed_offsets() -> None:
    target = torch.zeros(1, 17, 3)
    pred = target.clone()
    pred[0, :8] = torch.tensor([3.0, 4.0, 0.0])  # 5 on joints 0..7
    pred[0, 8:] = torch.tensor([5.0, 0.0, 12.0])  # 13 on joints 8..16
    torch.testing.assert_close(per_joint_error(pred, target)[0], torch.tensor([5.0] * 8 + [13.0] * 9))
    assert mpjpe(pred, target).item() == pytest.approx((8 * 5 + 9 * 13) / 17)


def test_p_mpjpe_is_zero_under_similarity_transform() -> None:
    target = random_poses(5)
    c, s = math.cos(0.7), math.sin(0.7)
    rz = torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    c, s = math.cos(-1.2), math.sin(-1.2)
    rx = torch.tensor([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]], dtype=torch.float64)
    pred = 1.7 * target @ (rz @ rx) + torch.tensor([0.4, -2.0, 5.0], dtype=torch.float64)
    assert mpjpe(pred, target).min() > 0.1  # the transform really moves the pose
    assert p_mpjpe(pred, target).abs().max() < 1e-9
    assert p_mpjpe(pred, target).shape == (5,)


def test_p_mpjpe_reflection_fix_matches_independent_fit() -> None:
    target = random_poses(4, seed=3)
    pred = mirror_x(target) + 0.01 * random_poses(4, seed=4)  # mirror image: no proper rotation maps it back
    got = p_mpjpe(pred, target)
    want = torch.tensor([ref_p_mpjpe(p.numpy(), t.numpy()) for p, t in zip(pred, target)], dtype=torch.float64)
    assert want.min() > 0.05  # an improper (reflecting) fit would give ~0.01 here
    torch.testing.assert_close(got, want, rtol=1e-9, atol=1e-9)


def test_p_mpjpe_matches_brute_force_least_squares() -> None:
    """Search over rotation vector, log-scale and translation for the least-squares fit of a mirrored pose."""
    target = random_poses(1, seed=7)[0].numpy()
    pred = mirror_x(torch.from_numpy(target)).numpy()

    def moved(v: np.ndarray) -> np.ndarray:
        return math.exp(v[3]) * Rotation.from_rotvec(v[:3]).apply(pred) + v[4:]

    starts = [np.concatenate([Rotation.random(random_state=k).as_rotvec(), np.zeros(4)]) for k in range(6)]
    fits = [minimize(lambda v: float(((moved(v) - target) ** 2).sum()), x0, method="BFGS",
                     options={"gtol": 1e-12}) for x0 in starts]
    best = min(fits, key=lambda f: f.fun)
    want = float(np.linalg.norm(moved(best.x) - target, axis=1).mean())
    got = p_mpjpe(torch.from_numpy(pred)[None], torch.from_numpy(target)[None]).item()
    assert got == pytest.approx(want, rel=1e-6)
    assert got == pytest.approx(ref_p_mpjpe(pred, target), rel=1e-9)


def test_p_mpjpe_planar_mirror_is_a_rotation() -> None:
    target = random_poses(3, seed=5)
    target[..., 2] = 0.0  # a planar pose's mirror image is its 180-degree rotation about y
    assert p_mpjpe(mirror_x(target), target).abs().max() < 1e-9


def test_p_mpjpe_collapsed_prediction_is_spread_of_target() -> None:
    target = random_poses(2, seed=6)
    pred = torch.zeros_like(target)  # best similarity fit of a single point is scale 0 at the centroid
    want = torch.linalg.norm(target - target.mean(dim=1, keepdim=True), dim=-1).mean(dim=-1)
    torch.testing.assert_close(p_mpjpe(pred, target), want)


def test_p_mpjpe_float32_runs_in_float64() -> None:
    target = random_poses(2, seed=8, dtype=torch.float32) * 1000.0  # millimetres
    pred = 2.0 * target + 300.0
    out = p_mpjpe(pred, target)
    assert out.dtype == torch.float32 and out.abs().max() < 1e-3


# ---------------------------------------------------------------- functional: PCK / AUC


def test_pck_subset_is_the_14_3dhp_joints() -> None:
    assert PCK_JOINTS == (1, 2, 3, 4, 5, 6, 8, 10, 11, 12, 13, 14, 15, 16)


def constructed_errors() -> tuple[torch.Tensor, torch.Tensor]:
    """Errors along x: 7 PCK joints 0 mm, 4 at 100 mm, 3 at 200 mm; excluded joints 0, 7, 9 at 1000 mm."""
    target = torch.zeros(1, 17, 3)
    pred = target.clone()
    for j, e in zip(PCK_JOINTS, [0.0] * 7 + [100.0] * 4 + [200.0] * 3):
        pred[0, j, 0] = e
    pred[0, [0, 7, 9], 0] = 1000.0
    return pred, target


def test_pck_on_constructed_errors() -> None:
    pred, target = constructed_errors()
    assert pck(pred, target).item() == pytest.approx(11 / 14)
    assert pck(pred, target, threshold=100.0).item() == pytest.approx(7 / 14)  # strictly below
    assert pck(pred, target, joints=range(17)).item() == pytest.approx(11 / 17)


def test_auc_on_constructed_errors() -> None:
    pred, target = constructed_errors()
    # thresholds 0 (nothing passes), 5..100 (20 thresholds, 7 pass), 105..150 (10 thresholds, 11 pass)
    assert auc(pred, target).item() == pytest.approx((20 * 7 / 14 + 10 * 11 / 14) / 31)


def test_auc_of_constant_error_is_share_of_thresholds_above_it() -> None:
    target = torch.zeros(2, 17, 3)
    pred = target + torch.tensor([0.0, 72.5, 0.0])
    torch.testing.assert_close(auc(pred, target), torch.full((2,), 16 / 31))  # 75, 80, ..., 150
    torch.testing.assert_close(auc(target, target), torch.full((2,), 30 / 31))  # all but threshold 0
    assert auc(pred, target, thresholds=[50.0, 100.0]).tolist() == [0.5, 0.5]


def test_functional_errors_are_specific() -> None:
    with pytest.raises(ValueError, match=r"mpjpe: .*pred \(2, 17, 3\) and target \(2, 16, 3\)"):
        mpjpe(torch.zeros(2, 17, 3), torch.zeros(2, 16, 3))
    with pytest.raises(ValueError, match="needs 17 joints.*got 16"):
        pck(torch.zeros(2, 16, 3), torch.zeros(2, 16, 3))
    with pytest.raises(ValueError, match=r"joint indices \[17\] out of range for poses with 17 joints"):
        auc(torch.zeros(1, 17, 3), torch.zeros(1, 17, 3), joints=[0, 17])
    with pytest.raises(TypeError, match="floating-point"):
        p_mpjpe(torch.zeros(1, 17, 3, dtype=torch.int64), torch.zeros(1, 17, 3, dtype=torch.int64))


# ---------------------------------------------------------------- losses


def test_joint_weights_are_the_spec_values() -> None:
    assert JOINT_WEIGHTS == (1, 1, 2.5, 2.5, 1, 2.5, 2.5, 1, 1, 1, 1.5, 1.5, 4, 4, 1.5, 4, 4)


def test_weighted_mpjpe_and_mpjpe_loss() -> None:
    target = torch.zeros(2, 17, 3)
    pred = target.clone()
    pred[0, 12] = torch.tensor([0.0, 3.0, 4.0])  # error 5 on LElbow (weight 4), nothing else
    assert weighted_mpjpe(pred, target).item() == pytest.approx(4 * 5 / (2 * 17))
    assert mpjpe_loss(pred, target).item() == pytest.approx(5 / (2 * 17))
    assert weighted_mpjpe(pred, target, torch.ones(17)).item() == pytest.approx(5 / (2 * 17))


def test_losses_have_finite_gradients_at_zero_error() -> None:
    pred = torch.zeros(3, 17, 3, requires_grad=True)  # root-relative: joint 0 error is always exactly 0
    (weighted_mpjpe(pred, torch.zeros(3, 17, 3)) + mpjpe_loss(pred, torch.zeros(3, 17, 3))).backward()
    assert torch.isfinite(pred.grad).all()


def test_weighted_mpjpe_rejects_wrong_weight_count() -> None:
    with pytest.raises(ValueError, match=r"one value per joint, shape \(17,\), got shape \(16,\)"):
        weighted_mpjpe(torch.zeros(1, 17, 3), torch.zeros(1, 17, 3), torch.ones(16))


# ---------------------------------------------------------------- PoseErrorMetric


def test_groupwise_vs_framewise_means_with_unequal_counts() -> None:
    target = random_poses(4, seed=9)
    shift = torch.tensor([[0.006, 0.008, 0.0]] * 3 + [[0.0, 0.03, 0.04]], dtype=torch.float64)  # 10, 10, 10, 50 mm
    metric = PoseErrorMetric(3, ["Walk", "Climb", "Jump"])
    metric.update(target + shift[:, None], target, torch.tensor([0, 0, 0, 2]))
    out = metric.compute()
    assert out["mpjpe_framewise"].item() == pytest.approx((3 * 10 + 50) / 4)  # 20 mm
    assert out["mpjpe"].item() == pytest.approx((10 + 50) / 2)  # 30 mm; empty "Climb" is left out
    assert out["p_mpjpe"].item() < 1e-9 and out["p_mpjpe_framewise"].item() < 1e-9  # pure translations
    assert set(out["per_group"]) == {"Walk", "Jump"} and out["n"].item() == 4
    assert out["per_group"]["Walk"]["n"] == 3 and out["per_group"]["Jump"]["mpjpe"] == pytest.approx(50.0)


def test_p_mpjpe_aggregation_against_reference() -> None:
    target = random_poses(5, seed=10)
    pred = mirror_x(target) + 0.02 * random_poses(5, seed=11)
    group = torch.tensor([1, 0, 1, 1, 0])
    ref = np.array([ref_p_mpjpe(p.numpy(), t.numpy()) for p, t in zip(pred, target)]) * 1000.0  # mm
    ref_mpjpe = np.linalg.norm((pred - target).numpy(), axis=-1).mean(-1) * 1000.0
    metric = PoseErrorMetric(2)
    metric.update(pred[:2], target[:2], group[:2])  # two updates accumulate like one
    metric.update(pred[2:], target[2:], group[2:])
    out = metric.compute()
    g0, g1 = ref[[1, 4]].mean(), ref[[0, 2, 3]].mean()
    assert out["p_mpjpe"].item() == pytest.approx((g0 + g1) / 2, rel=1e-9)
    assert out["p_mpjpe_framewise"].item() == pytest.approx(ref.mean(), rel=1e-9)
    assert out["per_group"]["1"]["p_mpjpe"] == pytest.approx(g1, rel=1e-9)
    assert out["mpjpe"].item() == pytest.approx((ref_mpjpe[[1, 4]].mean() + ref_mpjpe[[0, 2, 3]].mean()) / 2)


def test_mask_drops_rows() -> None:
    target = torch.zeros(3, 17, 3)
    pred = target + torch.tensor([0.0, 0.0, 0.01])  # 10 mm
    pred[2] = 1.0  # a padded duplicate with a huge error, masked out
    metric = PoseErrorMetric(1)
    metric.update(pred, target, torch.zeros(3, dtype=torch.int64), mask=torch.tensor([True, True, False]))
    out = metric.compute()
    assert out["n"].item() == 2 and out["mpjpe_framewise"].item() == pytest.approx(10.0)


def test_pose_error_metric_errors_are_specific() -> None:
    metric = PoseErrorMetric(3)
    with pytest.raises(RuntimeError, match="no poses were counted"), pytest.warns(UserWarning, match="before"):
        metric.compute()
    poses = torch.zeros(2, 17, 3)
    with pytest.raises(ValueError, match=r"group values must lie in \[0, 3\), found \[-1\]"):
        metric.update(poses, poses, torch.tensor([0, -1]))
    with pytest.raises(ValueError, match=r"group must be an integer tensor of shape \(2,\), got torch.float32"):
        metric.update(poses, poses, torch.tensor([0.0, 1.0]))
    with pytest.raises(ValueError, match=r"mask must be a bool tensor of shape \(2,\), got torch.int64"):
        metric.update(poses, poses, torch.tensor([0, 1]), mask=torch.tensor([1, 0]))
    with pytest.raises(ValueError, match="group_names has 2 names for num_groups=3"):
        PoseErrorMetric(3, ["a", "b"])


# ---------------------------------------------------------------- PCKMetric


def test_pck_metric_is_frame_weighted_per_scene() -> None:
    target = torch.zeros(5, 17, 3)
    err_m = torch.tensor([0.1, 0.1, 0.2, 0.1, 0.2])  # metres; 100 mm passes 150, 200 mm fails
    pred = target + torch.stack([err_m, torch.zeros(5), torch.zeros(5)], dim=-1)[:, None]
    scene = torch.tensor([0, 0, 0, 2, 2])
    metric = PCKMetric(3, ["GS", "noGS", "Outdoor"])
    metric.update(pred, target, scene)
    out = metric.compute()
    assert out["pck"].item() == pytest.approx(100 * 3 / 5)  # frame-weighted, not (200/3 + 50) / 2
    assert out["auc"].item() == pytest.approx(100 * (3 * 10 / 31) / 5)  # 100 mm passes 105..150 only
    assert out["mpjpe"].item() == pytest.approx((3 * 100 + 2 * 200) / 5)
    gs = out["per_group"]["GS"]
    assert gs["pck"] == pytest.approx(100 * 2 / 3) and gs["n"] == 3
    assert gs["mpjpe"] == pytest.approx(400 / 3)
    assert out["per_group"]["Outdoor"]["pck"] == pytest.approx(50.0)
    assert out["per_group"]["Outdoor"]["auc"] == pytest.approx(100 * 5 / 31)
    assert "noGS" not in out["per_group"]  # no frames there


# ---------------------------------------------------------------- DistributedSampler padding


@pytest.mark.parametrize(("n", "world", "shuffle"), [(23, 2, False), (10, 4, True), (7, 3, False)])
def test_padding_mask_keeps_each_sample_exactly_once(n: int, world: int, shuffle: bool) -> None:
    dataset = list(range(n))
    kept: list[int] = []
    for rank in range(world):
        local = list(DistributedSampler(dataset, num_replicas=world, rank=rank, shuffle=shuffle, seed=1))
        for start in range(0, len(local), 2):  # batches of 2
            batch = local[start:start + 2]
            mask = distributed_padding_mask(n, world, rank, start, len(batch))
            kept += [i for i, m in zip(batch, mask.tolist()) if m]
    assert sorted(kept) == dataset
