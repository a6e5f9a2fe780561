"""What Hydra needs before it composes a config: drpose's OmegaConf resolvers and the configs that are
Python defaults (the detector-noise table, ``data/noise_config/detector``), registered once on import."""

from __future__ import annotations

import os
from dataclasses import asdict

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from drpose.geometry.calibration import ASSET_DIR
from drpose.locations import conf_dir
from drpose.protocols import config_value


def _asset(name: str) -> str:
    path = ASSET_DIR / name
    if not path.is_file():
        raise FileNotFoundError(f"packaged asset not found: {path}")
    return str(path)


def _project_root() -> str:
    """The repository root for an editable install (where ``conf/`` sits), else the working directory."""
    return str(conf_dir().parent) if conf_dir().is_dir() else os.getcwd()


def _wandb_offline() -> bool:
    """W&B stays offline unless WANDB_MODE=online says otherwise."""
    return os.environ.get("WANDB_MODE", "offline") != "online"


def _dirname(text: str, limit: int = 120) -> str:
    """A folder name from a job's overrides: path separators replaced, long names shortened."""
    text = str(text).replace("/", "_").replace("\\", "_")
    return text if len(text) <= limit else text[: limit - 3] + "..."


def register_resolvers() -> None:
    """Register drpose's resolvers (idempotent)."""
    OmegaConf.register_new_resolver("drpose_asset", _asset, replace=True)
    OmegaConf.register_new_resolver("drpose_wandb_offline", _wandb_offline, replace=True)
    OmegaConf.register_new_resolver("drpose_root", _project_root, replace=True)
    OmegaConf.register_new_resolver("drpose_dirname", _dirname, replace=True)
    OmegaConf.register_new_resolver("drpose_protocol", config_value, replace=True)


def register_configs() -> None:
    """Store the detector-noise table as the config ``data/noise_config/detector`` (used by data=synthetic
    and data=mocap): the defaults of :class:`drpose.data.detector_noise.DetectorNoiseConfig` are its one source."""
    from drpose.data.detector_noise import DetectorNoiseConfig

    table = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(DetectorNoiseConfig()).items()}
    ConfigStore.instance().store(group="data/noise_config", name="detector", node=table)


register_resolvers()
register_configs()
