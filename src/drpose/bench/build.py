"""The benchmark's model and data: the repository's configs composed by Hydra, as ``python train.py`` composes
them (``predictor=<name> refiner=<name> data=<synthetic | cmu>``), or a trained ``--ckpt``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

import drpose.cli.hydra_config  # noqa: F401  (registers the resolvers the configs use)
from drpose.lit.build import drpose_module
from drpose.lit.drpose_module import DRPoseModule
from drpose.lit.loading import load_drpose

# The config groups a DRPoseModule reads.
MODULE_KEYS = ("predictor", "refiner", "diffusion", "sampler", "optim", "stages")


# Rows per split of a real dataset in the benchmark (evenly spaced, so every clip is represented): enough for
# 16 training steps at batch 512 and for the test poses of the sampling rows.
REAL_DATA_LIMIT = 8192


def data_choice(data: str, stored: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """(``conf/data`` option, overrides) of the benchmark's inputs: ``--data``, where ``auto`` takes the data a
    checkpoint was trained on (``stored``: its stored data config) when that is CMU (its test poses, its 2D
    source) and the synthetic data otherwise."""
    trained_on_cmu = str(stored.get("_target_", "")).endswith("CMUDataModule")
    choice = data if data != "auto" else ("cmu" if trained_on_cmu else "synthetic")
    overrides = {"keypoints": stored["keypoints"]} if choice == "cmu" and trained_on_cmu else {}
    return choice, overrides


def compose_config(args: argparse.Namespace, data: str, data_overrides: dict[str, Any]) -> DictConfig:
    """The ``train`` config of ``--conf-dir`` with ``--predictor``, ``--refiner``, ``--seed``, the data option
    ``data`` (``data_overrides`` as ``data.<key>=<value>``) and ``--cache-dir``."""
    overrides = [f"predictor={args.predictor}", f"refiner={args.refiner}", f"data={data}", f"seed={args.seed}"]
    overrides += [f"data.{k}={'null' if v is None else v}" for k, v in data_overrides.items()]
    if args.cache_dir is not None:
        overrides.append(f"paths.cache_dir={Path(args.cache_dir).resolve()}")
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(Path(args.conf_dir).resolve()), version_base="1.3"):
        return compose(config_name="train", overrides=overrides)


def load_trained(ckpt: Path) -> DRPoseModule:
    """The DRPoseModule of a trained refiner checkpoint (``--ckpt``), in eval mode."""
    module, _ = load_drpose(ckpt)
    if module.refiner is None:
        raise ValueError(f"--ckpt {ckpt}: a predictor-only checkpoint; the benchmark needs a refiner "
                         "checkpoint (refiner.ckpt or a refiner-stage Lightning checkpoint)")
    return module.eval()


def random_module(args: argparse.Namespace, cfg: DictConfig) -> DRPoseModule:
    """A DRPoseModule with random weights (seeded by ``--seed``) from the composed config, in eval mode."""
    torch.manual_seed(args.seed)
    return drpose_module({k: OmegaConf.to_container(cfg[k], resolve=True) for k in MODULE_KEYS}).eval()


def build_data(cfg: DictConfig) -> L.LightningDataModule:
    """The DataModule exactly as the composed ``data`` group configures it, set up."""
    dm = instantiate(OmegaConf.to_container(cfg.data, resolve=True))
    dm.setup()
    return dm


def trainer_settings(cfg: DictConfig) -> dict[str, Any]:
    """The composed ``trainer`` group as keyword arguments of ``L.Trainer``."""
    settings = OmegaConf.to_container(cfg.trainer, resolve=True)
    settings.pop("_target_")
    return settings
