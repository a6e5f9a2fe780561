"""The benchmark's model and data: the repository's configs composed by Hydra, as ``python train.py`` composes
them (``predictor=<name> refiner=<name> data=synthetic``), or a trained ``--ckpt``."""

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

import drpose.config  # noqa: F401  (registers the resolvers the configs use)
from drpose.lit.build import drpose_module
from drpose.lit.drpose_module import DRPoseModule
from drpose.runner import load_drpose

# The config groups a DRPoseModule reads.
MODULE_KEYS = ("predictor", "refiner", "diffusion", "sampler", "optim", "stages")


def compose_config(args: argparse.Namespace, data_overrides: dict[str, Any]) -> DictConfig:
    """The ``train`` config of ``--conf-dir`` with ``--predictor``, ``--refiner``, ``--seed``, the synthetic data
    (``data_overrides`` as ``data.<key>=<value>``) and ``--cache-dir``."""
    overrides = [f"predictor={args.predictor}", f"refiner={args.refiner}", "data=synthetic", f"seed={args.seed}"]
    overrides += [f"data.{k}={'null' if v is None else v}" for k, v in data_overrides.items()]
    if args.cache_dir is not None:
        overrides.append(f"paths.cache_dir={Path(args.cache_dir).resolve()}")
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(Path(args.conf_dir).resolve()), version_base="1.3"):
        return compose(config_name="train", overrides=overrides)


def build_module(args: argparse.Namespace, cfg: DictConfig, device: torch.device) -> DRPoseModule:
    """A DRPoseModule from ``--ckpt``, or with random weights (seeded by ``--seed``) from the composed config."""
    if args.ckpt is not None:
        module, _ = load_drpose(args.ckpt)
        if module.refiner is None:
            raise ValueError(f"--ckpt {args.ckpt}: a predictor-only checkpoint; the benchmark needs a refiner "
                             "checkpoint (refiner.ckpt or a refiner-stage Lightning checkpoint)")
        return module.to(device).eval()
    torch.manual_seed(args.seed)
    return drpose_module({k: OmegaConf.to_container(cfg[k], resolve=True) for k in MODULE_KEYS}).to(device).eval()


def build_data(cfg: DictConfig) -> L.LightningDataModule:
    """The embedded synthetic dataset exactly as the composed ``data`` group configures it, set up."""
    dm = instantiate(OmegaConf.to_container(cfg.data, resolve=True))
    dm.setup()
    return dm


def trainer_settings(cfg: DictConfig) -> dict[str, Any]:
    """The composed ``trainer`` group as keyword arguments of ``L.Trainer``."""
    settings = OmegaConf.to_container(cfg.trainer, resolve=True)
    settings.pop("_target_")
    return settings
