"""Untrusted checkpoints: a stored ``_target_`` outside drpose is refused before anything is built (one
``error:`` line, exit 2, no traceback), and loading never runs code from the file (weights_only=True)."""

from __future__ import annotations

import copy
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from drpose.checkpoints.stored import stored_config
from drpose.checkpoints.trust import UntrustedCheckpoint, calls_resolver, check_targets, is_drpose_object
from drpose.lit.loading import load_drpose

from conftest import REPO, TINY, compose

SMALL = [*TINY, "predictor=mlp", "predictor.hidden=16", "predictor.stages=1", "refiner=sgct", "refiner.dim=8",
         "refiner.num_layers=1", "refiner.num_heads=2"]


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory) -> dict:
    from drpose.lit.build import drpose_module

    cfg = stored_config(compose("train", tmp_path_factory.mktemp("trust"), SMALL))
    return {"kind": "drpose", "cfg": cfg, "state_dict": drpose_module(cfg).state_dict(), "epoch": 0}


def _crafted(ckpt: dict, section: str, target: str, **args) -> dict:
    out = copy.deepcopy(ckpt)
    node = out["cfg"]
    for key in section.split("."):
        node = node.setdefault(key, {})
    node["_target_"] = target
    node.update(args)
    return out


def test_drpose_objects_only() -> None:
    assert is_drpose_object("drpose.data.videopose.VideoPoseDataModule")
    for target in ("subprocess.run", "shutil.rmtree", "os.system", "builtins.exec", "drpose.io.os.system",
                   "drpose.cli.train.instantiate", "drpose.io.atomic_write_bytes", "drpose.nothing.Here", "drpose.", "drpose.data.videopose.np",
                   "drpose.data.videopose.VideoPoseDataModule.__init__.__globals__", 3, None):
        assert not is_drpose_object(target), target


@pytest.mark.parametrize("target", ["subprocess.run", "shutil.rmtree", "os.system", "drpose.io.os.system"])
@pytest.mark.parametrize("section", ["data", "predictor", "refiner", "data.generator", "diffusion.extra"])
def test_foreign_target_anywhere_is_refused_before_building(tmp_path, ckpt, section, target) -> None:
    path = tmp_path / "crafted.ckpt"
    torch.save(_crafted(ckpt, section, target), path)
    with pytest.raises(UntrustedCheckpoint) as err:
        load_drpose(path)
    message = str(err.value)
    assert "\n" not in message and str(path) in message and repr(target) in message and f"cfg.{section}._target_" in message


def test_lightning_hyper_parameters_are_checked_too(tmp_path, ckpt) -> None:
    crafted = _crafted(ckpt, "data", "subprocess.run")
    lightning = {"hyper_parameters": {"cfg": crafted["cfg"], "kind": "drpose"}, "state_dict": ckpt["state_dict"]}
    with pytest.raises(UntrustedCheckpoint, match=r"hyper_parameters\.cfg\.data\._target_ = 'subprocess.run'"):
        check_targets(lightning, tmp_path / "last.ckpt")


def test_run_sections_are_not_built_and_not_checked(tmp_path, ckpt) -> None:
    """trainer / logger / callbacks record the training run (Lightning classes, test callbacks): eval uses its
    own, so a checkpoint trained with them still loads."""
    path = tmp_path / "ok.ckpt"
    torch.save(_crafted(ckpt, "callbacks.stop", "interrupt_callbacks.SignalAt"), path)
    module, cfg = load_drpose(path)
    assert cfg["trainer"]["_target_"] == "lightning.pytorch.Trainer" and module.refiner is not None


def test_eval_cli_refuses_with_one_line_and_runs_nothing(tmp_path, ckpt) -> None:
    marker = tmp_path / "ran"
    path = tmp_path / "crafted.ckpt"
    torch.save(_crafted(ckpt, "data", "subprocess.run", _args_=[["touch", str(marker)]]), path)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(REPO / "eval.py"), f"ckpt_path={path}", f"hydra.run.dir={tmp_path / 'e'}",
                           f"paths.log_dir={tmp_path / 'outputs'}", "logger=none"],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and f"checkpoint {path}: refusing cfg.data._target_ = 'subprocess.run'" in errors[0]
    assert not marker.exists()


class _RunsCode:
    """Unpickling this calls open(marker, "w"): proof that code ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return open, (str(self.marker), "w")


def test_loading_never_unpickles_code(tmp_path, ckpt) -> None:
    marker = tmp_path / "ran"
    path = tmp_path / "pickled.ckpt"
    torch.save({**ckpt, "epoch": _RunsCode(marker)}, path)
    with pytest.raises(ValueError, match=rf"cannot read checkpoint {path} safely \(weights_only=True\)"):
        load_drpose(path)
    assert not marker.exists()


@pytest.mark.parametrize("where, value", [
    ("data.subjects", ["S1", "${oc.env:DRPOSE_TRUST_TEST_SECRET}"]),  # would read the environment when built
    ("predictor.hidden", "${oc.decode:'16'}"),
    ("data.root", "${data.${oc.env:HOME}}"),  # a resolver nested in a reference
    ("trainer.default_root_dir", "${drpose_root:}"),  # run sections too: a resolved config has none
])
def test_resolver_interpolations_are_refused_before_building(tmp_path, ckpt, where, value) -> None:
    crafted = copy.deepcopy(ckpt)
    section, key = where.split(".")
    crafted["cfg"][section][key] = value
    path = tmp_path / "interp.ckpt"
    torch.save(crafted, path)
    with pytest.raises(UntrustedCheckpoint) as err:
        load_drpose(path)
    message = str(err.value)
    located = f"cfg.{where}" if isinstance(value, str) else f"cfg.{where}[1]"
    assert "\n" not in message and str(path) in message and f"refusing {located} = " in message
    assert "resolvers" in message


def test_lightning_hyper_parameters_interpolations_are_checked_too(tmp_path, ckpt) -> None:
    cfg = copy.deepcopy(ckpt["cfg"])
    cfg["data"]["batch_size"] = "${oc.env:USER}"
    lightning = {"hyper_parameters": {"cfg": cfg, "kind": "drpose"}, "state_dict": ckpt["state_dict"]}
    with pytest.raises(UntrustedCheckpoint,
                       match=r"refusing hyper_parameters\.cfg\.data\.batch_size = '\$\{oc\.env:USER\}'"):
        check_targets(lightning, tmp_path / "last.ckpt")


def test_plain_references_pass(tmp_path, ckpt) -> None:
    """``${a.b}`` copies a stored value and calls nothing: allowed (stored configs are resolved, so rare)."""
    crafted = copy.deepcopy(ckpt)
    crafted["cfg"]["data"]["note"] = "batch ${data.batch_size} of ${..name} ${data.subjects[0]}"
    check_targets(crafted, tmp_path / "plain.ckpt")
    assert not calls_resolver("${data.batch_size}") and calls_resolver("${oc.env:HOME}")
