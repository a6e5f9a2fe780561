"""Pinned conventions of stage 2: the refiner's conditioning pose y_bar (``refiner.condition``), the root
convention of refined poses and the training target. Expected values are computed here by hand (the flip
is written out with the Human3.6M left/right joint lists), never by the code under test."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from conftest import TINY, compose

LEFT, RIGHT = [4, 5, 6, 11, 12, 13], [1, 2, 3, 14, 15, 16]


def hand_flip(pose: torch.Tensor) -> torch.Tensor:
    """Mirror x and swap the left and right joints (any trailing coordinate count)."""
    out = pose.clone()
    out[..., 0] = -out[..., 0]
    out[..., LEFT + RIGHT, :] = out[..., RIGHT + LEFT, :]
    return out


class ToyPredictor(nn.Module):
    """Not flip-equivariant: f(flip x) != flip f(x) (the +0.3 offset and the joint-index term)."""

    def __init__(self) -> None:
        super().__init__()
        self.unused = nn.Parameter(torch.zeros(1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        j = torch.arange(17, dtype=x.dtype) * 0.01
        return torch.stack([x[..., 0] + 0.3, 2.0 * x[..., 1], x[..., 0] ** 2 + j], dim=-1)  # (B, 17, 3)


def toy(x: torch.Tensor) -> torch.Tensor:
    """The same map as ToyPredictor, for the expectations."""
    out = torch.empty(*x.shape[:-1], 3)
    out[..., 0] = x[..., 0] + 0.3
    out[..., 1] = 2.0 * x[..., 1]
    out[..., 2] = x[..., 0] ** 2 + torch.arange(17) * 0.01
    return out


class RecordingRefiner(nn.Module):
    """Records every call's (y_t, y_bar, x, t) and returns a fixed pose (nonzero root)."""

    def __init__(self, pose: torch.Tensor) -> None:
        super().__init__()
        self.pose = pose
        self.calls: list[dict[str, torch.Tensor]] = []

    def forward(self, y_t, y_bar, x, t):
        self.calls.append({"y_t": y_t.clone(), "y_bar": y_bar.clone(), "x": x.clone(), "t": t.clone()})
        return self.pose.expand(len(y_t), -1, -1).clone() + 0.0 * y_t.sum()


def expected_y_bar(x: torch.Tensor, condition: str) -> tuple[torch.Tensor, torch.Tensor]:
    """(normal pass, mirrored pass) conditioning for 2D input x, by the documented rule."""
    plain, mirrored = toy(x), toy(hand_flip(x))
    if condition == "paper":
        return plain, mirrored
    mean = 0.5 * (plain + hand_flip(mirrored))
    return mean, hand_flip(mean)


def make_module(tmp_path, condition: str, pose: torch.Tensor, loss=None, **sampler):
    """A DRPoseModule of the toy parts, with the composed config's schedule and sampler settings."""
    from drpose.checkpoints.stored import stored_config
    from drpose.diffusion.schedule import create_diffusion
    from drpose.lit.common import LOSSES
    from drpose.lit.drpose_module import DRPoseModule

    cfg = stored_config(compose("train", tmp_path, [*TINY, "refiner=sgct", "refiner.num_layers=1"]))
    return DRPoseModule(
        predictor=ToyPredictor(), refiner=RecordingRefiner(pose).eval(), diffusion=create_diffusion(**cfg["diffusion"]),
        loss=loss or LOSSES["weighted_mpjpe"], optimizer=None,
        sampler={**cfg["sampler"], "H": 1, "K": 1, "flip": True, **sampler}, condition=condition,
        val_sampler={"H": 1, "K": 1},
    )


def arrays(n: int, seed: int = 0):
    from drpose.data.dataset import PoseArrays

    g = np.random.default_rng(seed)
    p3 = g.normal(0, 0.2, (n, 17, 3)).astype(np.float32)
    p3[:, 0] = 0.0  # root-relative, metres
    return PoseArrays(
        pose_2d=g.uniform(-0.8, 0.8, (n, 17, 2)).astype(np.float32), pose_3d=p3,
        root=np.tile(np.array([0.1, 0.2, 4.0], np.float32), (n, 1)),
        camera=np.tile(np.array([1.1, 1.1, 0.01, -0.02, 0, 0, 0, 0, 0], np.float32), (n, 1)),
        action=np.zeros(n, np.int64), subject=np.zeros(n, np.int64), action_names=["A"], subject_names=["S"],
    )


@pytest.mark.parametrize("condition", ["flip_mean", "paper"])
def test_training_conditions_on_the_documented_y_bar_and_targets_the_ground_truth(tmp_path, condition):
    from drpose.data.dataset import PoseDataset

    targets = []
    loss = lambda pred, target: (targets.append(target.clone()), (pred - target).abs().mean())[1]  # noqa: E731
    module = make_module(tmp_path, condition, torch.zeros(1, 17, 3), loss=loss)
    module.refiner.train()
    a = arrays(3)
    ds = PoseDataset(a, flip=True)
    ds.cache_predictions(module.cached_poses)  # what on_fit_start has the DataModule do
    batch = ds.__getitems__(list(range(6)))
    torch.manual_seed(7)
    module.training_step(batch, 0)

    x = torch.as_tensor(a.pose_2d)
    normal, mirrored = expected_y_bar(x, condition)
    call = module.refiner.calls[0]
    # rows 0..2: the clips as recorded; rows 3..5: their mirrored copies, whose input 2D is flip(x)
    torch.testing.assert_close(call["x"], torch.cat([x, hand_flip(x)]))
    torch.testing.assert_close(call["y_bar"][:3], normal)
    if condition == "paper":
        torch.testing.assert_close(call["y_bar"][3:], toy(hand_flip(x)))  # f(flip x) for input flip(x)
    else:
        torch.testing.assert_close(call["y_bar"][3:], hand_flip(normal))
    # Target: the ground-truth root-relative pose in metres (mirrored for the mirrored copies).
    gt = torch.as_tensor(a.pose_3d)
    torch.testing.assert_close(targets[0], torch.cat([gt, hand_flip(gt)]))
    # The refiner's input is the forward process of that same x0: y_t = sqrt(ab_t) x0 + sqrt(1 - ab_t) eps.
    torch.manual_seed(7)
    t = torch.randint(0, module.diffusion.T, (6,), dtype=torch.int64)
    eps = torch.randn(6, 17, 3)
    ab = module.diffusion.alpha_bar.double()[t][:, None, None]
    y_t = (ab.sqrt() * targets[0].double() + (1 - ab).sqrt() * eps.double()).clamp(-module.diffusion.clamp,
                                                                                    module.diffusion.clamp)
    torch.testing.assert_close(call["t"], t)
    torch.testing.assert_close(call["y_t"].double(), y_t, atol=1e-6, rtol=0)


@pytest.mark.parametrize("condition", ["flip_mean", "paper"])
def test_validation_and_test_passes_get_the_documented_y_bar(tmp_path, condition):
    from drpose.data.dataset import PoseDataset

    module = make_module(tmp_path, condition, torch.zeros(1, 17, 3))
    a = arrays(4, seed=1)
    x = torch.as_tensor(a.pose_2d)
    normal, mirrored = expected_y_bar(x, condition)
    ds = PoseDataset(a, flip=False)
    ds.cache_predictions(module.cached_poses)
    batch = ds.__getitems__(list(range(4)))
    flip_tta = 0.5 * (toy(x) + hand_flip(toy(hand_flip(x))))
    torch.testing.assert_close(batch["initial"], flip_tta)  # the reported initial pose is the flip TTA mean

    module.validation_step(batch, 0)
    initial, _, _, flip_gap = module.predict_batch(batch)
    torch.testing.assert_close(initial, flip_tta)
    torch.testing.assert_close(flip_gap, toy(x) - hand_flip(toy(hand_flip(x))))  # the passes' disagreement
    assert len(module.refiner.calls) == 2  # one validation call, one test call (K=1, both passes together)
    for call in module.refiner.calls:
        torch.testing.assert_close(call["x"], torch.cat([x, hand_flip(x)]))
        torch.testing.assert_close(call["y_bar"][:4], normal)  # the normal pass
        torch.testing.assert_close(call["y_bar"][4:], mirrored)  # the mirrored pass


def test_paper_condition_refuses_a_missing_mirrored_y_bar(tmp_path):
    module = make_module(tmp_path, "paper", torch.zeros(1, 17, 3))
    batch = {"pose_2d": torch.zeros(2, 17, 2), "index": torch.arange(2)}
    with pytest.raises(ValueError, match="needs y_bar_flipped"):
        module.hypotheses(batch, torch.zeros(2, 17, 3))


def test_unknown_condition_is_refused(tmp_path):
    with pytest.raises(ValueError, match="refiner.condition='mean'"):
        make_module(tmp_path, "mean", torch.zeros(1, 17, 3))


def test_root_convention_zeroes_joint_0_and_keeps_the_other_joints(tmp_path):
    """A refiner whose output root is nonzero: joint 0 becomes 0, the other joints stay where the
    refiner put them (no shift by the predicted root), and the metrics follow that rule."""
    from drpose.evaluation.evaluator import PoseEvaluator

    g = torch.Generator().manual_seed(3)
    pose = torch.rand(1, 17, 3, generator=g) * 0.6 - 0.3
    pose[0, 0] = torch.tensor([0.2, -0.1, 0.05])  # nonzero root
    module = make_module(tmp_path, "flip_mean", pose, flip=False)
    a = arrays(5, seed=2)
    from drpose.data.dataset import PoseDataset

    batch = PoseDataset(a).__getitems__(list(range(5)))
    initial, hyps, _, flip_gap = module.predict_batch(batch)
    expect = pose[0].clone()
    expect[0] = 0.0
    torch.testing.assert_close(hyps, expect.expand(5, 1, 17, 3))
    ev = PoseEvaluator(a.action_names)
    ev.update(batch, initial, hyps, flip_gap=flip_gap)
    flat, _ = ev.compute()
    gt = torch.as_tensor(a.pose_3d).double()
    by_hand = (expect.double() - gt).norm(dim=-1).mean() * 1000.0
    assert flat["p_agg/mpjpe_framewise"] == pytest.approx(float(by_hand), rel=1e-6)


def test_condition_is_stored_in_the_checkpoint_and_used_by_eval(tmp_path):
    from drpose.cli.train import train
    from drpose.lit.loading import load_drpose

    cfg = compose("train", tmp_path, [*TINY, "refiner=sgct", "refiner.num_layers=1", "refiner.condition=paper",
                                      "predictor=mlp"])
    results = train(cfg)
    module, stored = load_drpose(results["checkpoint"])
    assert stored["refiner"]["condition"] == "paper" and module.condition == "paper"
