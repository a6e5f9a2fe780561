"""The LightningModules take their parts (issue 11): the optimiser factory of the ``optim`` config, the
DataModule's own cache of the frozen predictor's poses, the test pass that leaves the module and the
DataModule as they were, and checkpoints whose stored config names only drpose classes. Expected values are
written out here (the LR schedule by hand), never taken from the code under test."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import TINY, compose

SMALL = [*TINY, "predictor=mlp", "predictor.hidden=16", "predictor.stages=1", "refiner=sgct", "refiner.dim=8",
         "refiner.num_layers=1", "refiner.num_heads=2"]


def _lrs(optimizer_factory, epochs: int) -> list[float]:
    opt = optimizer_factory([torch.nn.Parameter(torch.zeros(2))])
    sched = opt.schedule()
    out = []
    for _ in range(epochs):
        out.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    return out


def test_optim_config_is_the_published_adam_schedule(tmp_path):
    from drpose.checkpoints.stored import stored_config
    from drpose.lit.build import optimizer_from_cfg
    from drpose.lit.common import PublishedAdam

    ocfg = stored_config(compose("train", tmp_path, ["optim.lr=1e-3"]))["optim"]
    assert ocfg["_target_"] == "drpose.lit.common.PublishedAdam" and ocfg["_partial_"] is True
    factory = optimizer_from_cfg(ocfg)
    opt = factory([torch.nn.Parameter(torch.zeros(1))])
    assert type(opt) is PublishedAdam and isinstance(opt, torch.optim.Adam)
    assert opt.param_groups[0]["amsgrad"] is True and opt.param_groups[0]["lr"] == 1e-3
    # After each finished epoch e (1-based): x0.5 when e % 5 == 0, else x0.95.
    by_hand = [1e-3, 1e-3 * 0.95, 1e-3 * 0.95**2, 1e-3 * 0.95**3, 1e-3 * 0.95**4, 1e-3 * 0.95**4 * 0.5,
               1e-3 * 0.95**5 * 0.5]
    assert _lrs(factory, 7) == pytest.approx(by_hand, rel=1e-12)
    # A config stored before optim named its class (no _target_), upgraded, gives the same optimiser.
    from drpose.checkpoints.stored import upgrade_config

    stored = {"predictor": {"name": "mlp"}, "optim": {k: v for k, v in ocfg.items() if not k.startswith("_")}}
    old = optimizer_from_cfg(upgrade_config(stored)["optim"])
    assert _lrs(old, 7) == pytest.approx(by_hand, rel=1e-12)


class FakePredictions:
    """A cache function that records its calls: value r for recorded row r, -r for its mirrored copy."""

    def __init__(self) -> None:
        self.calls: list[torch.Tensor] = []

    def __call__(self, pose_2d: torch.Tensor):
        self.calls.append(pose_2d.clone())
        rows = torch.arange(len(pose_2d), dtype=torch.float32)
        return {"initial": (rows, -rows), "y_bar": (rows + 100, -rows - 100)}


@pytest.mark.parametrize("flip_train", [True, False])
def test_datamodule_fills_its_own_cache_of_flipped_rows(tmp_path, flip_train):
    from hydra.utils import instantiate

    cfg = compose("train", tmp_path, [*TINY, f"data.flip_train={flip_train}"])
    dm = instantiate(cfg.data)
    predict = FakePredictions()
    dm.cache_predictions(predict, splits=("train", "val", "nonexistent"))
    train, val = dm.dataset("train"), dm.dataset("val")
    n = train.n
    # One call per split, on the recorded 2D poses only (the mirrored copies reuse the same pass).
    assert len(predict.calls) == 2
    torch.testing.assert_close(predict.calls[0], torch.as_tensor(train.arrays.pose_2d))
    rows = torch.arange(n, dtype=torch.float32)
    expect = torch.cat([rows, -rows]) if flip_train else rows
    assert len(train) == (2 * n if flip_train else n)
    torch.testing.assert_close(train.tensors["initial"], expect)
    torch.testing.assert_close(train.tensors["y_bar"], torch.cat([rows + 100, -rows - 100]) if flip_train else rows + 100)
    batch = train.__getitems__([0, len(train) - 1])
    assert batch["initial"].tolist() == ([0.0, -(n - 1.0)] if flip_train else [0.0, n - 1.0])
    torch.testing.assert_close(val.tensors["initial"], torch.arange(val.n, dtype=torch.float32))  # val: no flip


def test_test_pass_sets_nothing_on_the_module_or_the_datamodule(tmp_path, tiny_refiner_ckpt):
    from hydra.utils import instantiate

    from drpose.checkpoints.stored import read_checkpoint
    from drpose.evaluation.test_run import run_test
    from drpose.lit.loading import load_drpose
    from drpose.settings import EvalSettings

    ckpt = read_checkpoint(tiny_refiner_ckpt)
    module, stored = load_drpose(ckpt)
    dm = instantiate(stored["data"])
    before_module, before_dm = dict(vars(module)), dict(vars(dm))
    sampler_before = dict(module.sampler)
    cfg = compose("eval", tmp_path, [f"ckpt_path={tiny_refiner_ckpt}", "sampler.H=3", "sampler.K=2", "logger=none",
                                     "trainer.enable_progress_bar=false", "eval.figures=2", "eval.per_step=true",
                                     "eval.split=val"])
    settings = EvalSettings.from_config(cfg.eval, cfg.sampler)
    results = run_test(module, dm, ckpt, settings, cfg, tmp_path / "run", extra={"data": {}})
    assert results["split"] == "val" and results["H"] == 3 and len(results["per_step/j_agg/mpjpe"]) == 2
    assert len(list((tmp_path / "run" / "figures").glob("sample_*.png"))) == 2
    assert module.sampler == sampler_before and module.sampler["H"] != 3
    assert set(vars(module)) == set(before_module) and set(vars(dm)) - {"datasets"} == set(before_dm) - {"datasets"}
    for key in ("evaluator", "per_step", "figure_samples"):
        assert not hasattr(module, key)
    assert not hasattr(dm, "eval_split")


def test_with_sampler_shares_the_networks_and_leaves_the_module(tmp_path):
    from drpose.checkpoints.stored import stored_config
    from drpose.lit.build import drpose_module

    module = drpose_module(stored_config(compose("train", tmp_path, SMALL)))
    other = module.with_sampler({**module.sampler, "H": 7, "return_steps": True})
    assert other.sampler["H"] == 7 and module.sampler["H"] == 2 and "return_steps" not in module.sampler
    assert other.predictor is module.predictor and other.refiner is module.refiner
    assert other.diffusion is module.diffusion and other.cfg == module.cfg


def test_stored_optim_target_is_checked_and_old_lightning_checkpoints_load(tmp_path):
    from drpose.checkpoints.files import save_checkpoint
    from drpose.checkpoints.stored import stored_config
    from drpose.checkpoints.trust import UntrustedCheckpoint
    from drpose.lit.build import drpose_module
    from drpose.lit.loading import load_drpose

    cfg = stored_config(compose("train", tmp_path, SMALL))
    torch.manual_seed(0)
    module = drpose_module(cfg)
    crafted = {**cfg, "optim": {**cfg["optim"], "_target_": "torch.optim.SGD"}}
    path = tmp_path / "crafted.ckpt"
    save_checkpoint({"kind": "drpose", "cfg": crafted, "state_dict": module.state_dict()}, path)
    with pytest.raises(UntrustedCheckpoint, match=r"cfg\.optim\._target_ = 'torch.optim.SGD'"):
        load_drpose(path)
    # A Lightning checkpoint of the layout before the parts: hyper_parameters {cfg, kind}, optim without _target_.
    old_cfg = {**cfg, "optim": {"lr": 5e-4, "amsgrad": True, "decay": 0.95, "decay_every_5": 0.5}}
    lightning = {"hyper_parameters": {"cfg": old_cfg, "kind": "drpose"}, "state_dict": module.state_dict(),
                 "epoch": 0, "global_step": 1, "pytorch-lightning_version": "2.6"}
    path = tmp_path / "old_last.ckpt"
    save_checkpoint(lightning, path)
    loaded, stored = load_drpose(path)
    assert stored["optim"]["_target_"] == "drpose.lit.common.PublishedAdam"
    for key, value in module.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value), key
    # The module's own Lightning hyper-parameters keep that layout (what trust.check_targets reads).
    assert set(module.hparams) == {"cfg", "kind"} and module.hparams["kind"] == "drpose"
    assert np.isclose(module.hparams["cfg"]["optim"]["lr"], cfg["optim"]["lr"])


def _reachable(start: str) -> set[str]:
    """Every drpose module ``start`` imports, directly or through others (top-level and function imports)."""
    from test_import_rules import SRC, drpose_imports

    files = {".".join(p.relative_to(SRC.parent).with_suffix("").parts).removesuffix(".__init__"): p
             for p in SRC.rglob("*.py")}

    def deps(name: str) -> set[str]:
        out = set()
        for imp in drpose_imports(files[name]):
            parts = imp.split(".")
            out |= {".".join(parts[:k]) for k in range(len(parts), 0, -1) if ".".join(parts[:k]) in files}
        return out - {name}

    seen, todo = set(), [start]
    while todo:
        for dep in deps(todo.pop()) - seen:
            seen.add(dep)
            todo.append(dep)
    return seen


@pytest.mark.parametrize("module", ["drpose.evaluation.uncertainty", "drpose.lit.loading", "drpose.lit.trainer", "drpose.lit.build",
                                    "drpose.evaluation.callback"])
def test_no_import_runs_back_to_the_runner(module):
    """The calibrate <-> runner cycle (lazy imports of runner inside calibrate) is gone: the runner imports
    calibrate, loading and trainers; none of them reaches the runner again."""
    reach = _reachable(module)
    assert "drpose.evaluation.test_run" not in reach and module not in reach
    assert "drpose.evaluation.uncertainty" in _reachable("drpose.evaluation.test_run")
