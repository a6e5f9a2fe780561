"""Two gloo processes, each updating on its share of an odd-sized test set, match one process on all of it."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from torch.utils.data import DistributedSampler

from drpose.metrics import PCKMetric, PoseErrorMetric, distributed_padding_mask

N, WORLD, GROUPS = 23, 2, 3  # 23 poses: DistributedSampler pads one repeat to make 12 + 12


def make_data() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    target = torch.randn(N, 17, 3, generator=g) * 0.3  # (N, 17, 3) metres
    pred = target + torch.randn(N, 17, 3, generator=g) * 0.08
    group = torch.randint(0, GROUPS, (N,), generator=g)
    group[0] = 2  # the row DistributedSampler repeats; a rare group so padding visibly changes its mean
    return pred, target, group


def evaluate(rows: torch.Tensor, mask: torch.Tensor | None = None) -> dict[str, dict]:
    """Both metrics on the given rows of the test set (computed across all processes if initialised)."""
    pred, target, group = make_data()
    pose, pck = PoseErrorMetric(GROUPS, ["a", "b", "c"]), PCKMetric(GROUPS, ["a", "b", "c"])
    for metric in (pose, pck):
        for start in range(0, len(rows), 5):  # batches of 5
            batch = rows[start:start + 5]
            metric.update(pred[batch], target[batch], group[batch],
                          mask=None if mask is None else mask[start:start + 5])
    return {"pose": pose.compute(), "pck": pck.compute()}


def _worker(rank: int, port: int, out: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=WORLD)
    try:
        strided = evaluate(torch.arange(rank, N, WORLD))  # uneven shares: 12 and 11 rows
        local = torch.tensor(list(DistributedSampler(range(N), num_replicas=WORLD, rank=rank, shuffle=False)))
        keep = distributed_padding_mask(N, WORLD, rank, 0, len(local))
        masked, padded = evaluate(local, keep), evaluate(local)
        if rank == 0:
            torch.save({"strided": strided, "masked": masked, "padded": padded}, out)
    finally:
        dist.destroy_process_group()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def assert_same(got: dict, want: dict) -> None:
    assert got.keys() == want.keys()
    for key, value in want.items():
        if isinstance(value, dict):
            assert_same(got[key], value)
        else:
            assert float(got[key]) == pytest.approx(float(value), rel=1e-12, abs=1e-12), key


def test_two_processes_match_one(tmp_path: Path) -> None:
    if not dist.is_available() or not dist.is_gloo_available():
        pytest.skip("torch.distributed with the gloo backend is not available in this torch build")
    single = evaluate(torch.arange(N))
    out = tmp_path / "ddp.pt"
    mp.spawn(_worker, args=(free_port(), str(out)), nprocs=WORLD, join=True)
    results = torch.load(out, weights_only=False)
    assert_same(results["strided"], single)
    assert_same(results["masked"], single)
    # Without the mask the sampler's repeated row 0 is counted twice.
    assert results["padded"]["pose"]["n"].item() == N + 1
    assert results["padded"]["pose"]["mpjpe"].item() != pytest.approx(single["pose"]["mpjpe"].item(), rel=1e-9)
