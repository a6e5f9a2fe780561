"""The one seed formula: every per-epoch random stream (batch order, the global RNG) from (seed, epoch)."""

from __future__ import annotations


def epoch_seed(seed: int, epoch: int) -> int:
    """Seed of epoch ``epoch`` of a run seeded ``seed``: distinct for every (seed, epoch) with epoch < 1,000,003."""
    return int(seed) * 1_000_003 + int(epoch)
