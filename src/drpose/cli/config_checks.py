"""Checks of a run's config that can be made before anything is built, so a user mistake is one line.

Lightning prints its own INFO lines (the seed, the devices) as soon as a run starts; a data folder that
does not exist would otherwise only be noticed inside ``Trainer.fit``, after them. ``train.py`` and
``eval.py`` call :func:`check_data_files` on the data config first: the files every dataset of the
VideoPose3D family (``root`` + ``file_*`` + ``camera_file``) and the mocap dataset (``path``) read.
:func:`check_overrides` turns an override Hydra cannot apply (``data.roots=...``) into one line naming the
valid keys (:func:`drpose.errors.reports_override_errors`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from drpose.errors import UserError
from drpose.metrics.uncertainty import SPREADS


def _plain(data: Mapping[str, Any] | DictConfig) -> dict[str, Any]:
    if isinstance(data, DictConfig):
        return OmegaConf.to_container(data, resolve=True)  # type: ignore[return-value]
    return dict(data)


def data_files(data: Mapping[str, Any] | DictConfig) -> list[tuple[str, Path]]:
    """(option, path) of each file the data config names: ``path``, and ``file_*`` / ``camera_file`` under ``root``.

    ``file_2d``'s ``{keypoints}`` is filled in from ``keypoints`` (as the DataModules do); a ``camera_file``
    of null means the copy carried in the package.
    """
    cfg = _plain(data)
    out: list[tuple[str, Path]] = []
    if cfg.get("path") is not None:
        out.append(("path", Path(str(cfg["path"]))))
    if cfg.get("root") is None:
        return out
    root = Path(str(cfg["root"]))
    for key, value in cfg.items():
        if value is None or not (key.startswith("file_") or key == "camera_file"):
            continue
        name = str(value)
        if "{keypoints}" in name and cfg.get("keypoints") is not None:
            name = name.format(keypoints=cfg["keypoints"])
        out.append((key, root / name))  # an absolute camera_file stays absolute
    return out


def check_data_files(data: Mapping[str, Any] | DictConfig) -> None:
    """A UserError naming the option and the path when ``data.root`` is not a folder or a file it names is absent."""
    cfg = _plain(data)
    if cfg.get("root") is not None:
        root = Path(str(cfg["root"]))
        if not root.is_dir():
            what = "is a file, not a folder" if root.exists() else "does not exist"
            raise UserError(f"data.root={root} {what}: give data.root=<the folder with the dataset's files> "
                            f"(drpose-prepare writes them; README 'Data')")
    for key, path in data_files(cfg):
        if not path.is_file():
            what = "is a folder, not a file" if path.is_dir() else "does not exist"
            raise UserError(f"data.{key}: {path} {what}: check data.root and data.{key}"
                            + (" and data.keypoints" if key == "file_2d" else ""))


def check_spreads(cfg: DictConfig) -> None:
    """``eval.spread`` and ``calibration.spread`` name an uncertainty spread (a key of SPREADS)."""
    for group in ("eval", "calibration"):
        node = cfg.get(group)
        spread = node.get("spread") if isinstance(node, DictConfig) else None
        if spread is not None and spread not in SPREADS:
            raise UserError(f"{group}.spread={spread}: expected one of {sorted(SPREADS)} (docs/uncertainty.md)")


def check_run_config(cfg: DictConfig) -> None:
    """What can be checked of a run's config before anything is built: the uncertainty spreads and the data
    files (not for eval.py's ``data=from_ckpt``, whose dataset comes from the checkpoint: eval.py checks the
    merged config)."""
    check_spreads(cfg)
    if "data" not in cfg or not isinstance(cfg.data, DictConfig) or cfg.data.get("_from_ckpt_", False):
        return
    check_data_files(cfg.data)


# Hydra flags (the run is left to Hydra): --multirun/-m, --cfg/-c, --help/-h, --hydra-help, --info, --run ...
def check_overrides(config_name: str, args: list[str]) -> None:
    """Compose ``config_name`` with the command line's overrides; a UserError if Hydra cannot.

    An unknown key names the keys its parent has, e.g. ``data.roots is not an option of data; its options:
    ...``. Nothing is checked when a Hydra flag is given or a Hydra instance is already initialised.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError

    import drpose.cli.hydra_config  # noqa: F401  (its resolvers and structured configs, as the entry points have them)
    from drpose.locations import conf_dir

    if any(a.startswith("-") for a in args) or GlobalHydra.instance().is_initialized():
        return
    overrides = [a for a in args if not a.lstrip("+~").startswith(("hydra.", "hydra/"))]
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            compose(config_name, overrides=overrides)
            return
    except HydraException as err:
        cause = err.__cause__
        key = getattr(cause, "full_key", None)
        if not (isinstance(cause, (ConfigKeyError, ConfigAttributeError)) and key):
            text = str(err).split("\nConfig search path")[0]  # an unknown option: the list of the available ones
            raise UserError(" ".join(text.split()) or type(err).__name__) from None
    parent, _, _ = str(key).rpartition(".")
    others = [a for a in overrides if not a.lstrip("+~").startswith(f"{key}=")]
    options: list[str] = []
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            composed = compose(config_name, overrides=others)
            node = OmegaConf.select(composed, parent) if parent else composed
        if isinstance(node, DictConfig):
            options = sorted(str(k) for k in node.keys() if not str(k).startswith("_"))
    except HydraException:
        pass
    where = f" of {parent}" if parent else ""
    listed = f"; its options: {', '.join(options)}" if options else ""
    raise UserError(f"{key} is not an option{where}{listed} (to add a new key anyway: +{key}=<value>)")
