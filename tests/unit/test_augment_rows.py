"""The augmentation on training rows (drpose.data.augment_rows) against the CMU benchmark's own files: every
part off reproduces data_2d_cmu_gt.npz and the stored 3D; bone scales are per clip; the draws depend on
(seed, epoch, row) only; validation and test rows are never augmented; stage 2 recomputes the frozen
predictor's outputs for augmented rows."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from drpose.data.augment import BONE_GROUPS
from drpose.data.cmu import CMUDataModule
from drpose.data.validation import PoseDataError
from drpose.geometry.cameras import image_coordinates
from drpose.geometry.skeleton import BONES

from helpers import bone_lengths

SUBJECTS = ["CMU35", "CMU02-cc"]
STRIDE = 8
ALL_PARTS = ("bone_length", "bone_direction", "body_halves", "yaw", "tilt", "distance")


def _module(cmu_dir, keypoints="gt", **augment) -> CMUDataModule:
    return CMUDataModule(root=cmu_dir, keypoints=keypoints, train_subjects=SUBJECTS, val_subjects=["CMU49"],
                         stride=STRIDE, augment=augment or None)


def _pixels(pose_2d: torch.Tensor, resolution: np.ndarray) -> np.ndarray:
    """Normalised 2D (N, 17, 2) back to pixels with each row's image size (N, 2) (the inverse of the
    normalisation in docs/method.md#human36m-data)."""
    out = np.empty(pose_2d.shape)
    for size in np.unique(resolution, axis=0):
        rows = np.all(resolution == size, axis=1)
        out[rows] = image_coordinates(pose_2d[rows].double().numpy(), float(size[0]), float(size[1]))
    return out


def _file(path, key):
    return np.load(path, allow_pickle=True)[key].item()


def _expected_rows(cmu_dir):
    """Pixels (N, 17, 2) of data_2d_cmu_gt.npz and world mm (N, 17, 3) of data_3d_cmu.npz in the reader's row
    order (subject, clip by name, camera, frame), read here straight from the files."""
    d2, d3 = _file(cmu_dir / "data_2d_cmu_gt.npz", "positions_2d"), _file(cmu_dir / "data_3d_cmu.npz", "positions_3d")
    px, world = [], []
    for s in SUBJECTS:
        for a in sorted(d3[s]):
            for view in d2[s][a]:
                n = min(len(view), len(d3[s][a]))
                px.append(view[:n:STRIDE])
                world.append(d3[s][a][:n:STRIDE])
    return np.concatenate(px), np.concatenate(world)


def test_every_part_off_reproduces_the_benchmark_files(cmu_dir):
    ds = _module(cmu_dir, p=1.0).dataset("train")
    n = ds.n
    rows = np.arange(0, n, 5)
    plain = {k: v[rows] for k, v in ds.tensors.items()}
    batch = ds.__getitems__(rows.tolist())
    assert batch["augmented"].all()
    px, world_mm = _expected_rows(cmu_dir)
    got = _pixels(batch["pose_2d"], ds.arrays.resolution[rows])
    assert np.abs(got - px[rows]).max() < 0.01
    torch.testing.assert_close(batch["pose_3d"], plain["pose_3d"], rtol=0, atol=0)
    torch.testing.assert_close(batch["root"], plain["root"], rtol=0, atol=0)
    augmenter = ds.row_transform
    draws = augmenter._draws(rows, 0)[1]
    np.testing.assert_array_equal(augmenter.world_poses(rows, draws, 0), world_mm[rows].astype(np.float64) * 1e-3)
    # The mirrored copies: the same rows, mirrored (flip augmentation).
    mirrored = ds.__getitems__((rows + n).tolist())
    torch.testing.assert_close(mirrored["pose_2d"], ds.tensors["pose_2d"][rows + n], rtol=0, atol=1e-6)
    torch.testing.assert_close(mirrored["pose_3d"], ds.tensors["pose_3d"][rows + n], rtol=0, atol=0)


def test_fresh_detector_errors_follow_the_files_model(cmu_dir):
    px, _ = _expected_rows(cmu_dir)
    for spread, low, high in ((1.0, 6.5, 9.0), (1.5, 9.5, 13.0)):
        ds = _module(cmu_dir, "detector", p=1.0, detector_errors={"spread": spread}).dataset("train")
        rows = np.arange(0, ds.n, 3)
        got = _pixels(ds.__getitems__(rows.tolist())["pose_2d"], ds.arrays.resolution[rows])
        err = np.linalg.norm(got - px[rows], axis=-1).mean()  # the CMU README: mean error 7.7 px
        assert low < err < high, (spread, err)
    off = _module(cmu_dir, "detector", p=1.0, detector_errors={"enabled": False}).dataset("train")
    got = _pixels(off.__getitems__(rows.tolist())["pose_2d"], off.arrays.resolution[rows])
    assert np.abs(got - px[rows]).max() < 0.01


def test_bone_scales_are_per_clip_and_left_right_alike(cmu_dir):
    ds = _module(cmu_dir, p=1.0, bone_length={"enabled": True, "range": 0.2}).dataset("train")
    aug = ds.row_transform
    rows = np.arange(ds.n)
    draws = aug._draws(rows, 7)[1]
    ratio = bone_lengths(aug.world_poses(rows, draws, 7)) / bone_lengths(ds.arrays.world)  # (N, 16)
    child = [j for j, _ in BONES]
    for clip in np.unique(ds.arrays.clip)[:6]:
        r = ratio[ds.arrays.clip == clip]
        np.testing.assert_allclose(r, r[:1].repeat(len(r), 0), rtol=1e-9)  # one body per clip
        for joints in BONE_GROUPS.values():
            cols = [child.index(j) for j in joints]
            np.testing.assert_allclose(r[0, cols], r[0, cols[0]], rtol=1e-9)  # left and right alike
            assert 0.8 - 1e-9 <= r[0, cols[0]] <= 1.2 + 1e-9
    assert np.ptp(ratio[:, 0]) > 0.05  # clips differ
    world = aug.world_poses(rows, draws, 7)
    np.testing.assert_allclose(world[..., 2].min(-1), ds.arrays.world[..., 2].min(-1), atol=1e-9)


def test_draws_depend_on_seed_epoch_and_row_only(cmu_dir):
    on = {k: {"enabled": True} for k in ALL_PARTS}
    a = _module(cmu_dir, "detector", p=0.5, **on).dataset("train")
    b = _module(cmu_dir, "detector", p=0.5, **on).dataset("train")
    a.set_epoch(3)
    b.set_epoch(3)
    first = a.__getitems__([5, 9, 400, 2000])
    second = b.__getitems__([2000, 77, 9, 5])  # other batch mates, another order
    for key in ("pose_2d", "pose_3d", "root", "augmented"):
        torch.testing.assert_close(first[key][[0, 1, 3]], second[key][[3, 2, 0]], rtol=0, atol=0)
    share = a.__getitems__(list(range(2000)))["augmented"].float().mean()
    assert 0.45 < share < 0.55
    b.set_epoch(4)
    later = b.__getitems__(list(range(2000)))
    again = a.__getitems__(list(range(2000)))
    assert not torch.equal(later["augmented"], again["augmented"])


def test_evaluation_never_augments(cmu_dir):
    on = {k: {"enabled": True} for k in ALL_PARTS}
    dm, plain = _module(cmu_dir, "detector", p=1.0, **on), _module(cmu_dir, "detector")
    for split in ("val", "test"):
        assert dm.dataset(split).row_transform is None
        got, want = next(iter(dm.evaluation_loader(split))), next(iter(plain.evaluation_loader(split)))
        assert "augmented" not in got
        for key in want:
            torch.testing.assert_close(got[key], want[key], rtol=0, atol=0)
    train = next(iter(dm.train_dataloader()))
    assert train["augmented"].all()


def test_augment_stages_names_the_stages_whose_rows_are_augmented(cmu_dir):
    """augment.stages=[refiner]: the predictor stage's batches are the data as it is, the refiner's augmented,
    with the draws of a run that augments both (one augmenter, seeded by seed, epoch and row)."""
    only_refiner = _module(cmu_dir, "detector", p=1.0, stages=["refiner"], yaw={"enabled": True})
    both = _module(cmu_dir, "detector", p=1.0, yaw={"enabled": True})
    plain = _module(cmu_dir, "detector")
    rows = list(range(32))
    only_refiner.train_stage("predictor")
    got, want = only_refiner.dataset("train").__getitems__(rows), plain.dataset("train").__getitems__(rows)
    assert "augmented" not in got
    for key in want:
        torch.testing.assert_close(got[key], want[key], rtol=0, atol=0)
    only_refiner.train_stage("refiner")
    got, want = only_refiner.dataset("train").__getitems__(rows), both.dataset("train").__getitems__(rows)
    assert got["augmented"].all()
    torch.testing.assert_close(got["pose_2d"], want["pose_2d"], rtol=0, atol=0)
    assert not torch.equal(got["pose_2d"], plain.dataset("train").__getitems__(rows)["pose_2d"])
    for bad in (["refiner", "decoder"], [], "refiner"):
        with pytest.raises(PoseDataError, match="augment.stages: expected a"):
            _module(cmu_dir, p=1.0, stages=bad)


def test_stage_parts_keeps_some_parts_in_one_stage(cmu_dir):
    """augment.stage_parts={predictor: [distance]}: the predictor's rows are those of a run with distance alone
    on, the refiner's those of a run with every enabled part (the same draws: made whichever parts are on)."""
    parts = {"yaw": {"enabled": True}, "distance": {"enabled": True}}
    split = _module(cmu_dir, "detector", p=1.0, stage_parts={"predictor": ["distance"]}, **parts)
    distance_only = _module(cmu_dir, "detector", p=1.0, distance={"enabled": True})
    both = _module(cmu_dir, "detector", p=1.0, **parts)
    rows = list(range(32))
    for stage, want in (("predictor", distance_only), ("refiner", both)):
        split.train_stage(stage)
        got = split.dataset("train").__getitems__(rows)
        assert got["augmented"].all()
        for key in ("pose_2d", "pose_3d", "root"):
            torch.testing.assert_close(got[key], want.dataset("train").__getitems__(rows)[key], rtol=0, atol=0)
    # the distance alone keeps the root's direction (the ray through it) and the root-relative pose's bone lengths
    split.train_stage("predictor")
    plain = _module(cmu_dir, "detector").dataset("train").__getitems__(rows)
    got = split.dataset("train").__getitems__(rows)
    torch.testing.assert_close(got["root"] / got["root"].norm(dim=-1, keepdim=True),
                               plain["root"] / plain["root"].norm(dim=-1, keepdim=True), rtol=0, atol=1e-6)
    np.testing.assert_allclose(bone_lengths(got["pose_3d"].numpy()), bone_lengths(plain["pose_3d"].numpy()), atol=1e-5)
    with pytest.raises(PoseDataError, match=r"^augment.stage_parts.predictor: expected some of the enabled parts "
                                            r"\['yaw'\], found \['distance'\]$"):
        _module(cmu_dir, p=1.0, stage_parts={"predictor": ["distance"]}, yaw={"enabled": True})
    with pytest.raises(PoseDataError, match=r"^augment.stage_parts.predictor: predictor is not in augment.stages \['refiner'\]$"):
        _module(cmu_dir, p=1.0, stages=["refiner"], stage_parts={"predictor": ["yaw"]}, yaw={"enabled": True})
    with pytest.raises(PoseDataError, match=r"augment.stage_parts.refiner: expected a list of parts"):
        _module(cmu_dir, p=1.0, stage_parts={"refiner": "yaw"}, yaw={"enabled": True})


def test_stage_two_recomputes_the_predictor_for_augmented_rows(cmu_dir):
    from drpose.lit.drpose_module import DRPoseModule
    from drpose.models.registry import build_predictor

    torch.manual_seed(0)
    predictor = build_predictor("mlp", hidden=16, stages=1)
    module = DRPoseModule(predictor, None, None, None, None, {}, condition="paper").train()  # predictor in eval mode
    dm = _module(cmu_dir, "detector", p=0.5, yaw={"enabled": True})
    dm.cache_predictions(module.cached_poses, splits=("train",))
    batch = dm.dataset("train").__getitems__(list(range(64)))
    fresh = batch["augmented"]
    assert 0 < fresh.sum() < 64
    assert torch.isnan(batch["y_bar"][fresh]).all()  # the cache is stale there
    cached = batch["y_bar"][~fresh].clone()
    frozen = {k: v.clone() for k, v in predictor.state_dict().items()}
    predictor.train()  # as Lightning leaves it after a validation pass of a module built in train mode
    batch = module.on_after_batch_transfer(batch, 0)
    assert all(torch.equal(v, predictor.state_dict()[k]) for k, v in frozen.items())  # BatchNorm untouched
    with torch.no_grad():
        expected = predictor(batch["pose_2d"])  # condition=paper: y_bar = f(x) of the row's own 2D
    torch.testing.assert_close(batch["y_bar"], expected, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(batch["y_bar"][~fresh], cached, rtol=0, atol=0)  # the cache kept elsewhere
    assert torch.isfinite(batch["initial"]).all() and torch.isfinite(batch["y_bar_flipped"]).all()


def test_augmentation_refuses_windows_workers_and_bad_magnitudes(cmu_dir):
    import pytest

    from drpose.data.validation import PoseDataError

    with pytest.raises(PoseDataError, match=r"augment.p=0.5 with data.window=3"):
        CMUDataModule(root=cmu_dir, train_subjects=SUBJECTS, val_subjects=["CMU49"], window=3, augment={"p": 0.5})
    dm = CMUDataModule(root=cmu_dir, train_subjects=SUBJECTS, val_subjects=["CMU49"], stride=STRIDE, num_workers=2,
                       augment={"p": 0.5, "yaw": {"enabled": True}})
    with pytest.raises(PoseDataError, match=r"augment.p=0.5 needs data.num_workers=0: .*\(found data.num_workers=2\)"):
        dm.dataset("train")
    with pytest.raises(PoseDataError, match=r"^augment.yaw.max_deg: expected a number, found .wide.$"):
        _module(cmu_dir, p=0.5, yaw={"enabled": True, "max_deg": "wide"})
    with pytest.raises(PoseDataError, match=r"^augment.bone_length.enabled: expected true or false, found 1$"):
        _module(cmu_dir, p=0.5, bone_length={"enabled": 1})
    with pytest.raises(PoseDataError, match=r"^augment.distance.range: expected a list of numbers, found \(0.8, 'x'\)$"):
        _module(cmu_dir, p=0.5, distance={"enabled": True, "range": [0.8, "x"]})
