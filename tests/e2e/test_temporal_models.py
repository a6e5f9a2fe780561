"""predictor=tcn: the strided single-output form gives VideoPose3D's dilated TemporalModel's output (the same
weights, re-implemented here from the published formulas), sees exactly its receptive field, and the
LightningModules feed it the windows and refuse a window that does not fit."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from drpose.errors import UserError
from drpose.geometry.skeleton import NUM_JOINTS
from drpose.lit.common import check_windows, predict_dataset, predictor_input
from drpose.lit.predictor_module import PredictorModule
from drpose.metrics.losses import mpjpe_loss
from drpose.models.registry import build_predictor


def tcn(widths=(3, 3, 3), causal=False, channels=32):
    torch.manual_seed(0)
    model = build_predictor("tcn", filter_widths=list(widths), channels=channels, dropout=0.0, causal=causal)
    for m in model.modules():  # non-trivial BatchNorm statistics, so eval mode is not the identity
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.uniform_(-0.1, 0.1)
            m.running_var.uniform_(0.5, 1.5)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.uniform_(-0.1, 0.1)
    return model.eval()


def dilated_reference(model, x: torch.Tensor) -> torch.Tensor:
    """VideoPose3D's TemporalModel (dilated convolutions over the whole sequence, residuals sliced by
    ``pad + causal_shift``) with ``model``'s weights: (B, F, 17, 2) -> (B, F - RF + 1, 17, 3)."""
    bn = lambda layer, h: F.batch_norm(h, layer.running_mean, layer.running_var, layer.weight, layer.bias)  # noqa: E731
    widths = model.filter_widths
    h = x.reshape(x.shape[0], x.shape[1], -1).transpose(1, 2)  # (B, 34, F)
    h = F.relu(bn(model.expand[1], F.conv1d(h, model.expand[0].weight)))
    dilation = widths[0]
    for w, (conv, pointwise) in zip(widths[1:], model.blocks):
        pad = (w - 1) * dilation // 2
        shift = (w // 2) * dilation if model.causal else 0
        res = h[:, :, pad + shift : h.shape[2] - pad + shift]
        h = F.relu(bn(conv[1], F.conv1d(h, conv[0].weight, dilation=dilation)))
        h = res + F.relu(bn(pointwise[1], F.conv1d(h, pointwise[0].weight)))
        dilation *= w
    out = model.shrink(h).transpose(1, 2)  # (B, F', 48)
    out = out.reshape(x.shape[0], -1, NUM_JOINTS - 1, 3)
    return F.pad(out, (0, 0, 1, 0))  # (B, F', 17, 3)


@pytest.mark.parametrize("causal", [False, True])
@pytest.mark.parametrize("widths", [(3, 3, 3), (3, 3, 3, 3)])
def test_matches_the_dilated_temporal_model(widths, causal) -> None:
    model = tcn(widths, causal)
    rf = model.receptive_field
    assert rf == (27 if len(widths) == 3 else 81)
    x = torch.randn(2, rf + 4, NUM_JOINTS, 2)  # a sequence of RF + 4 frames
    with torch.no_grad():
        want = dilated_reference(model, x)  # (2, 5, 17, 3): one output per full receptive field
        for k in range(5):
            got = model(x[:, k : k + rf])  # the window of RF frames, its own frame centre (causal: last)
            torch.testing.assert_close(got, want[:, k], rtol=1e-4, atol=1e-5)
    assert got[:, 0].abs().max() == 0  # zero root


@pytest.mark.parametrize("causal", [False, True])
def test_output_depends_on_exactly_the_receptive_field(causal) -> None:
    model = tcn(causal=causal)
    x = torch.randn(1, 31, NUM_JOINTS, 2)  # longer than 27: cropped around the own frame
    own = 30 if causal else 15
    first, last = (own - 26, own) if causal else (own - 13, own + 13)
    with torch.no_grad():
        base = model(x)
        probes = [(first, True), (last, True), (first - 1, False)] + ([] if causal else [(last + 1, False)])
        for frame, changes in probes:
            y = x.clone()
            y[:, frame] += 1.0
            assert (not torch.allclose(model(y), base)) == changes, frame
    with pytest.raises(ValueError, match="set data.window=27"):
        model(torch.randn(1, 25, NUM_JOINTS, 2))


def test_windows_must_fit_the_predictor() -> None:
    model = tcn()
    check_windows(model, 27, False)
    check_windows(build_predictor("mlp", hidden=8, stages=1), 1, False)  # single-frame: no condition
    with pytest.raises(UserError, match="needs data.window >= 27 and data.causal=false"):
        check_windows(model, 9, False)
    with pytest.raises(UserError, match="data.causal=false"):
        check_windows(model, 27, True)
    with pytest.raises(UserError, match="set data.window"):
        predictor_input(model, {"pose_2d": torch.zeros(2, NUM_JOINTS, 2)})
    with pytest.raises(ValueError, match="a window of 9 frames for a receptive field of 27"):
        model(torch.zeros(1, 9, NUM_JOINTS, 2))
    with pytest.raises(ValueError, match=r"x expected shape \(B, T, 17, 2\)"):
        model(torch.zeros(1, 27, NUM_JOINTS * 2))
    with pytest.raises(ValueError, match="filter_widths must be odd and positive"):
        tcn(widths=(3, 2))


def test_stage_one_trains_on_windows_and_caches_by_slices() -> None:
    model = tcn(channels=16).train()
    module = PredictorModule(model, mpjpe_loss, lambda p: torch.optim.Adam(p, lr=1e-3))
    batch = {"pose_2d": torch.randn(4, NUM_JOINTS, 2), "pose_2d_window": torch.randn(4, 27, NUM_JOINTS, 2),
             "pose_3d": torch.randn(4, NUM_JOINTS, 3)}
    module.log = lambda *a, **k: None
    loss = module.training_step(batch, 0)
    loss.backward()
    assert model.expand[0].weight.grad is not None and torch.isfinite(loss)

    class Slices:  # what WindowView gives: (b, T, 17, 2) per slice of rows
        def __init__(self, w):
            self.w = w

        def __len__(self):
            return len(self.w)

        def __getitem__(self, rows):
            return self.w[rows]

    windows = torch.randn(7, 27, NUM_JOINTS, 2)
    plain, mirrored = predict_dataset(model, Slices(windows), chunk=3)  # three slices
    with torch.no_grad():
        model.eval()
        torch.testing.assert_close(plain, model(windows))
    assert plain.shape == mirrored.shape == (7, NUM_JOINTS, 3)


@pytest.mark.parametrize("models", [
    ["predictor=tcn", "predictor.channels=16", "predictor.filter_widths=[3,3]", "data.window=9", "refiner=sgct"],
    ["predictor=mlp", "data.window=3", "refiner=sgct", "refiner.window=3"],  # a window refiner alone
], ids=["tcn", "window_refiner"])
def test_a_temporal_model_trains_and_evaluates_end_to_end(tmp_path, models) -> None:
    """TINY synthetic run with a temporal predictor or a refiner conditioned on 3 frames: both stages train on
    windows, eval.py of the checkpoint takes the window from the stored data config and gives the training
    run's numbers, and other windows are refused in one line before the pass."""
    from drpose.cli.eval import evaluate
    from drpose.cli.train import train

    from conftest import TINY, compose

    temporal = [*models, "data.causal=true", "refiner.num_layers=1", "threads=1"]
    trained = train(compose("train", tmp_path / "t", [*TINY, *temporal]))
    assert trained["initial/mpjpe"] > 0 and trained["p_agg/mpjpe"] > 0
    evaluation = [f"ckpt_path={trained['checkpoint']}", "sampler.H=2", "sampler.K=2", "logger=none",
                  "trainer.enable_progress_bar=false", "eval.figures=0", "threads=1"]
    evaluated = evaluate(compose("eval", tmp_path / "e", evaluation))
    for key in ("initial/mpjpe", "p_agg/mpjpe", "j_agg/mpjpe"):
        assert evaluated[key] == pytest.approx(trained[key], abs=1e-9), key
    with pytest.raises(UserError, match="needs data.window|it needs data.window=3 and data.causal=true"):
        other = [o for o in TINY if o.startswith("data")] + ["data.window=7", "data.causal=true"]
        evaluate(compose("eval", tmp_path / "w", [*evaluation, *other]))


def test_cmu_temporal_recipe_is_the_cmu_recipe_with_a_window(tmp_path) -> None:
    from omegaconf import OmegaConf

    from conftest import compose

    single = OmegaConf.to_container(compose("train", tmp_path / "a", ["experiment=cmu"]), resolve=True)
    temporal = OmegaConf.to_container(compose("train", tmp_path / "b", ["experiment=cmu_temporal"]), resolve=True)
    assert temporal["predictor"]["name"] == "tcn" and temporal["data"]["window"] == 27
    assert temporal["predictor"]["causal"] is False and temporal["stages"]["predictor"]["loss"] == "mpjpe"
    for part in ("sampler", "diffusion", "optim", "calibration"):
        assert temporal[part] == single[part], part
    # the refiner reads the window's 2D: its condition is data.window frames wide, all else as the recipe's
    assert temporal["refiner"]["window"] == 27 and single["refiner"]["window"] == 1
    assert {k: v for k, v in temporal["refiner"].items() if k != "window"} == \
        {k: v for k, v in single["refiner"].items() if k != "window"}
    assert {k: v for k, v in temporal["data"].items() if k not in ("window", "augment")} == \
        {k: v for k, v in single["data"].items() if k not in ("window", "augment")}
    assert temporal["stages"]["refiner"] == single["stages"]["refiner"]
    # the one other difference: no augmentation (it replaces one frame's 2D, not a window's)
    assert single["augment"]["p"] == 0.5 and single["augment"]["stages"] == ["refiner"]
    assert temporal["augment"]["p"] == 0.0
    causal = compose("train", tmp_path / "c", ["experiment=cmu_temporal", "data.causal=true"])
    assert causal.predictor.causal is True and causal.refiner.causal is True  # both follow data.causal
