"""The thread default under sharing: cores less the busy ones, at least one; OMP_NUM_THREADS wins."""

from __future__ import annotations

import pytest
import torch

from drpose.threads import apply_thread_default, available_cores, busy_cores, default_threads


def test_default_threads_subtracts_busy_cores():
    assert default_threads(cores=2, busy=0.2) == 2  # idle: every core
    assert default_threads(cores=2, busy=1.2) == 1
    assert default_threads(cores=2, busy=2.1) == 1  # a 2-thread job beside us: one thread, never zero
    assert default_threads(cores=16, busy=3.6) == 12
    assert default_threads(cores=4, busy=9.0) == 1


def test_probes_are_sane():
    assert 1 <= available_cores() <= (__import__("os").cpu_count() or 1)
    assert busy_cores(samples=2, interval=0.0) >= 0.0


def test_omp_num_threads_wins(monkeypatch):
    before = torch.get_num_threads()
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    torch.set_num_threads(1)
    try:
        assert apply_thread_default() == 1
    finally:
        torch.set_num_threads(before)


def test_apply_sets_torch_threads(monkeypatch):
    before = torch.get_num_threads()
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.setattr("drpose.threads.busy_cores", lambda: 0.0)
    try:
        assert apply_thread_default() == available_cores() == torch.get_num_threads()
    finally:
        torch.set_num_threads(before)


def test_configure_threads_takes_auto_or_a_count(monkeypatch):
    from drpose.errors import UserError
    from drpose.threads import configure_threads

    before = torch.get_num_threads()
    try:
        assert configure_threads(1) == 1 == torch.get_num_threads()
        monkeypatch.setenv("OMP_NUM_THREADS", "1")
        assert configure_threads("auto") == 1  # the user's OMP_NUM_THREADS is left as it is
        for bad in (0, -2, "many", 1.5, True):
            with pytest.raises(UserError, match=r"threads=.*expected auto or a number of threads >= 1"):
                configure_threads(bad)
    finally:
        torch.set_num_threads(before)


def test_retuner_follows_the_cores_other_processes_use():
    """Hand-made samples of (machine busy s, own s): a neighbour busy on one of two cores, then gone."""
    from drpose.threads import ThreadRetuner

    clock = iter([0.0, 10.0, 12.0, 20.0]).__next__
    samples = iter([(0.0, 0.0), (10.0 + 10.0, 10.0), (30.0, 20.0)]).__next__  # start, +10 s, +20 s
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        retuner = ThreadRetuner(cores=2, every=5.0, clock=clock, sample=samples)
        # 10 s later: the machine was busy 20 core-s, 10 of them ours: the neighbour kept one core busy.
        assert retuner() == 1 and torch.get_num_threads() == 1
        assert retuner() is None  # 2 s later: too soon to look again
        # 10 s after the last look: 10 busy core-s, all ours: the neighbour is gone, the second core is back.
        assert retuner() == 2 and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def test_cpu_seconds_reads_proc_stat_and_says_none_without_it(tmp_path):
    from drpose.threads import cpu_seconds

    stat = tmp_path / "stat"
    stat.write_text("cpu  100 0 50 1000 20 0 10 0 0 0\ncpu0 1 2 3\n")  # user nice system idle iowait irq softirq
    import os

    busy, own = cpu_seconds(stat)
    assert busy == pytest.approx(160 / os.sysconf("SC_CLK_TCK")) and own >= 0.0  # all but idle and iowait
    assert cpu_seconds(tmp_path / "absent") is None
