"""UncertaintyMetric under two gloo processes (odd-sized set, DistributedSampler padding masked) equals one
process: the gathered "cat" states, and every number computed from them."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from torch.utils.data import DistributedSampler

from drpose.metrics import distributed_padding_mask
from drpose.metrics.uncertainty import UncertaintyMetric, spread_sigma, summarize

N, H, WORLD = 23, 4, 2


def make_data():
    g = torch.Generator().manual_seed(0)
    target = torch.randn(N, 17, 3, generator=g) * 0.3  # (N, 17, 3) metres
    target = target - target[:, :1]
    spread = 0.01 + 0.05 * torch.rand(N, 1, 17, 1, generator=g)
    hyps = target[:, None] + spread * torch.randn(N, H, 17, 3, generator=g)  # (N, H, 17, 3)
    pred = hyps.mean(1)
    flip_gap = 0.02 * torch.randn(N, 17, 3, generator=g)
    return hyps, pred, target, flip_gap


def evaluate(rows: torch.Tensor, mask: torch.Tensor | None = None) -> dict:
    hyps, pred, target, flip_gap = make_data()
    metric = UncertaintyMetric()
    for start in range(0, len(rows), 5):  # batches of 5
        b = rows[start:start + 5]
        metric.update(hyps[b], pred[b], target[b], b, flip_gap[b], mask=None if mask is None else mask[start:start + 5])
    arrays = metric.compute()
    sigma = spread_sigma(arrays["sigma_hypotheses"], arrays["sigma_flip"], "hypotheses+flip")
    res = summarize(sigma, arrays["error"], 1.7, baselines={"root": arrays["root_distance"]})
    return {**arrays, **{k: v for k, v in res.items() if isinstance(v, float)}}


def _worker(rank: int, port: int, out: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=WORLD)
    try:
        local = torch.tensor(list(DistributedSampler(range(N), num_replicas=WORLD, rank=rank, shuffle=False)))
        keep = distributed_padding_mask(N, WORLD, rank, 0, len(local))
        res = {"masked": evaluate(local, keep), "padded": evaluate(local)}
        if rank == 0:
            torch.save(res, out)
    finally:
        dist.destroy_process_group()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_match_one(tmp_path: Path) -> None:
    if not dist.is_available() or not dist.is_gloo_available():
        pytest.skip("torch.distributed with the gloo backend is not available in this torch build")
    single = evaluate(torch.arange(N))
    assert single["row"].tolist() == list(range(N)) and single["sigma_flip"].shape == (N, 16)
    out = tmp_path / "ddp.pt"
    mp.spawn(_worker, args=(free_port(), str(out)), nprocs=WORLD, join=True)
    res = torch.load(out, weights_only=False)
    got = res["masked"]
    assert got.keys() == single.keys()
    for key, want in single.items():
        if torch.is_tensor(want):
            assert torch.equal(got[key], want), key
        else:
            assert got[key] == pytest.approx(want, rel=1e-12, abs=1e-12), key
    assert len(res["padded"]["row"]) == N + 1  # without the mask the repeated row 0 is counted twice
