"""drpose.models.dropout: Bernoulli masks with the right rate, independent lanes, nn.Dropout semantics."""

from __future__ import annotations

import pytest
import torch

from drpose.models.dropout import Dropout, dropout, keep_mask


@pytest.mark.parametrize("p", [0.1, 0.5, 0.05])
def test_drop_rate_matches_p(p: float) -> None:
    torch.manual_seed(0)
    n = 400_000
    dropped = float((~keep_mask(torch.Size([n]), p, torch.device("cpu"))).float().mean())
    sd = (p * (1 - p) / n) ** 0.5  # binomial standard error
    assert abs(dropped - p) < 5 * sd


def test_lanes_of_one_draw_are_independent() -> None:
    """Each int64 draw feeds 4 consecutive elements: their masks must not be correlated."""
    torch.manual_seed(1)
    keep = keep_mask(torch.Size([100_000, 4]), 0.5, torch.device("cpu")).float()
    corr = torch.corrcoef(keep.T)
    off_diagonal = corr[~torch.eye(4, dtype=torch.bool)]
    assert off_diagonal.abs().max() < 0.02  # 5 standard errors of 1/sqrt(1e5) = 0.0032, doubled
    rate_per_lane = 1 - keep.mean(0)
    assert (rate_per_lane - 0.5).abs().max() < 0.01


def test_dropout_scales_kept_values_and_its_gradient() -> None:
    torch.manual_seed(2)
    x = torch.full((50_000,), 3.0, requires_grad=True)
    y = dropout(x, 0.2)
    kept = y != 0
    torch.testing.assert_close(y[kept], torch.full_like(y[kept], 3.0 / 0.8))  # 1 / (1 - p) scaling
    assert abs(float(kept.float().mean()) - 0.8) < 0.01
    y.sum().backward()
    torch.testing.assert_close(x.grad, kept.float() / 0.8)  # d(y)/d(x): the mask times the scale


def test_module_is_identity_in_eval_and_keeps_the_dtype() -> None:
    drop = Dropout(0.3)
    x = torch.randn(8, 17, 96)
    assert drop.eval()(x) is x
    assert drop.train()(x.bfloat16()).dtype == torch.bfloat16
    assert torch.equal(dropout(x, 1.0), torch.zeros_like(x))
    assert dropout(x, 0.0) is x
    assert repr(drop) == "Dropout(p=0.3)"
    with pytest.raises(ValueError, match=r"Dropout: p must be in \[0, 1\], got 1.5"):
        Dropout(1.5)


def test_masks_follow_the_torch_seed() -> None:
    torch.manual_seed(3)
    a = dropout(torch.ones(1000), 0.5)
    torch.manual_seed(3)
    assert torch.equal(a, dropout(torch.ones(1000), 0.5))
    assert not torch.equal(a, dropout(torch.ones(1000), 0.5))
