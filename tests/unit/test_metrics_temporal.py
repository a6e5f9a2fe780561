"""MPJVE and acceleration error against hand computations; the metric class differences only within one
(clip, camera), drops repeated rows, is order-free, says why it is NaN, and is the same on two processes."""

from __future__ import annotations

import math
import os
import socket
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from drpose.metrics.temporal import (
    TemporalErrorMetric,
    acceleration_error,
    mean_acceleration,
    velocity_error,
)


def along_x(xs: list[float], joints: int = 1) -> torch.Tensor:
    """(F, J, 3) poses whose every joint sits at (x, 0, 0) in frame f."""
    p = torch.zeros(len(xs), joints, 3, dtype=torch.float64)
    p[:, :, 0] = torch.tensor(xs, dtype=torch.float64)[:, None]
    return p


def test_velocity_and_acceleration_error_by_hand() -> None:
    pred, target = along_x([0, 1, 3, 6]), along_x([0, 0, 0, 0])
    # velocities 1, 2, 3 against 0; second differences 3-2*1+0 = 1, 6-2*3+1 = 1
    assert velocity_error(pred, target).tolist() == [1.0, 2.0, 3.0]
    assert acceleration_error(pred, target).tolist() == [1.0, 1.0]
    assert mean_acceleration(pred).tolist() == [1.0, 1.0]


def test_norm_is_per_joint_and_mean_over_joints() -> None:
    target = torch.zeros(2, 2, 3, dtype=torch.float64)
    pred = target.clone()
    pred[1, 0] = torch.tensor([3.0, 4.0, 0.0])  # joint 0 moves by a 3-4-5 step, joint 1 stays
    assert velocity_error(pred, target).tolist() == [2.5]  # (5 + 0) / 2, not the norm over all joints
    # A shared offset between prediction and truth changes nothing (differences only).
    assert velocity_error(pred + 7.0, target).tolist() == [2.5]


def metric_of(pred, target, group, clip, view, frame, groups=2, **kw) -> dict:
    m = TemporalErrorMetric(groups, [f"g{g}" for g in range(groups)], scale=1.0)
    m.update(pred, target, torch.as_tensor(group), torch.as_tensor(clip), torch.as_tensor(view),
             torch.as_tensor(frame), **kw)
    return m.compute()


def two_clips() -> tuple:
    """Clip 0 (group 0, view 0): x = 0, 1, 3, 6; clip 1 (group 1, view 0): x = 100, 110; truth still."""
    pred = torch.cat([along_x([0, 1, 3, 6]), along_x([100, 110])]).float()  # (6, 1, 3)
    target = torch.zeros_like(pred)
    return pred, target, [0, 0, 0, 0, 1, 1], [0, 0, 0, 0, 1, 1], [0] * 6, [0, 1, 2, 3, 0, 1]


def test_metric_by_hand_action_and_framewise() -> None:
    out = metric_of(*two_clips())
    # group 0 velocity terms 1, 2, 3 (mean 2), group 1: 10; the jump 6 -> 100 between clips is never a term
    assert out["reason"] == ""
    assert float(out["mpjve"]) == pytest.approx((2.0 + 10.0) / 2)
    assert float(out["mpjve_framewise"]) == pytest.approx((1 + 2 + 3 + 10) / 4)
    # acceleration: only clip 0 has triples (1, 1); clip 1 has two frames
    assert float(out["accel_error"]) == pytest.approx(1.0)
    assert out["per_group"]["g1"]["mpjve"] == pytest.approx(10.0)
    assert math.isnan(out["per_group"]["g1"]["accel_error"])
    assert int(out["n"]) == 6


def test_cameras_of_one_clip_are_separate_sequences() -> None:
    pred = torch.cat([along_x([0, 1]), along_x([50, 52])]).float()  # view 0 then view 1 of the same clip
    out = metric_of(pred, torch.zeros_like(pred), [0] * 4, [0] * 4, [0, 0, 1, 1], [0, 1, 0, 1])
    assert float(out["mpjve_framewise"]) == pytest.approx((1 + 2) / 2)


def test_shuffled_and_repeated_rows_give_the_same_result() -> None:
    pred, target, group, clip, view, frame = two_clips()
    want = metric_of(pred, target, group, clip, view, frame)
    perm = torch.tensor([5, 2, 0, 4, 3, 1, 0, 2])  # shuffled, rows 0 and 2 twice (sampler padding)
    pick = lambda a: torch.as_tensor(a)[perm]  # noqa: E731
    got = metric_of(pred[perm], target[perm], pick(group), pick(clip), pick(view), pick(frame))
    for key in ("mpjve", "accel_error", "mpjve_framewise", "accel_error_framewise", "n"):
        assert float(got[key]) == pytest.approx(float(want[key]))


def test_mask_drops_rows() -> None:
    pred, target, group, clip, view, frame = two_clips()
    keep = torch.tensor([True, True, True, True, False, False])  # clip 1 masked out
    out = metric_of(pred, target, group, clip, view, frame, mask=keep)
    assert float(out["mpjve"]) == pytest.approx(2.0) and list(out["per_group"]) == ["g0"]


def test_a_gap_gives_nan_and_says_why() -> None:
    pred, target, group, clip, view, frame = two_clips()
    frame = [0, 1, 3, 4, 0, 1]  # frame 2 of clip 0 missing, as after data.limit
    out = metric_of(pred, target, group, clip, view, frame)
    assert math.isnan(float(out["mpjve"])) and math.isnan(float(out["accel_error_framewise"]))
    assert "not consecutive" in out["reason"] and "from frame 1 to 3" in out["reason"]


def test_no_consecutive_pair_gives_nan() -> None:
    pred = along_x([0, 1]).float()
    out = metric_of(pred, torch.zeros_like(pred), [0, 0], [0, 1], [0, 0], [0, 0])  # two one-frame clips
    assert math.isnan(float(out["mpjve"])) and out["reason"]


def test_rows_without_order_give_nan() -> None:
    pred = along_x([0, 1, 2]).float()  # 3DHP-like rows: clip, view, frame unknown (-1)
    out = metric_of(pred, torch.zeros_like(pred), [0] * 3, [-1] * 3, [-1] * 3, [-1] * 3)
    assert math.isnan(float(out["mpjve"])) and "no (clip, camera, frame)" in out["reason"]


def test_bad_update_is_refused() -> None:
    m = TemporalErrorMetric(1)
    with pytest.raises(ValueError, match="frame must be an integer"):
        m.update(torch.zeros(2, 17, 3), torch.zeros(2, 17, 3), torch.zeros(2, dtype=torch.int64),
                 torch.zeros(2, dtype=torch.int64), torch.zeros(2, dtype=torch.int64), torch.zeros(2))


# ---- two processes ------------------------------------------------------------------------------------
def clip_data() -> tuple:
    g = torch.Generator().manual_seed(0)
    frames = [7, 5, 6]  # three clips of 7, 5 and 6 frames, two views each: 36 rows
    clip = torch.cat([torch.full((2 * f,), c) for c, f in enumerate(frames)])
    view = torch.cat([torch.arange(2).repeat_interleave(f) for f in frames])
    frame = torch.cat([torch.arange(f).repeat(2) for f in frames])
    group = (clip == 1).long()
    target = torch.randn(len(clip), 17, 3, generator=g).cumsum(0) * 0.01
    pred = target + torch.randn(len(clip), 17, 3, generator=g) * 0.02
    return pred, target, group, clip, view, frame


def ddp_evaluate(rows: torch.Tensor) -> dict:
    pred, target, group, clip, view, frame = clip_data()
    m = TemporalErrorMetric(2)
    for s in range(0, len(rows), 5):
        r = rows[s : s + 5]
        m.update(pred[r], target[r], group[r], clip[r], view[r], frame[r])
    return m.compute()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _worker(rank: int, port: int, out: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=2)
    try:
        n = len(clip_data()[0])
        rows = torch.arange(rank, n + 1, 2) % n  # 37 positions: row 0 repeated as DistributedSampler pads
        result = ddp_evaluate(rows)
        if rank == 0:
            torch.save(result, out)
    finally:
        dist.destroy_process_group()


def test_two_processes_match_one(tmp_path: Path) -> None:
    if not dist.is_available() or not dist.is_gloo_available():
        pytest.skip("torch.distributed with the gloo backend is not available in this torch build")
    single = ddp_evaluate(torch.arange(len(clip_data()[0])))
    out = tmp_path / "temporal.pt"
    mp.spawn(_worker, args=(free_port(), str(out)), nprocs=2, join=True)
    got = torch.load(out, weights_only=False)
    assert got["reason"] == "" and int(got["n"]) == int(single["n"]) == 36
    for key in ("mpjve", "accel_error", "mpjve_framewise", "accel_error_framewise"):
        assert float(got[key]) == pytest.approx(float(single[key]), rel=1e-12)
