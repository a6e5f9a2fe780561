"""What a checkpoint may build: only classes of drpose itself.

A checkpoint stores its run's resolved config, and ``eval.py`` instantiates the stored ``data._target_``.
Before anything is built, :func:`check_targets` refuses every ``_target_`` in the stored config that is not
a class defined in a ``drpose`` module. The name is checked by importing its ``drpose`` module and
looking the object up, not by its prefix alone: ``drpose.io.os.system`` names ``os.system`` (Hydra walks
attributes), and is refused. The run sections ``trainer``, ``logger`` and ``callbacks`` record how the run
was trained and are never instantiated from a checkpoint (eval uses its own), so they are not checked.

A stored config is resolved (``to_dict``), so it holds no OmegaConf interpolations; one that calls a resolver
(``${oc.env:SECRET}``, ``${oc.decode:...}``, drpose's own ``${drpose_root:}``) would run when eval builds the
data module from it, so :func:`check_interpolations` refuses it, anywhere in the stored config (run
sections included). Plain references to other keys (``${data.batch_size}``) only copy stored values and pass.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path
from typing import Any

from drpose.errors import UserError

RUN_SECTIONS = ("trainer", "logger", "callbacks")
# ``${a.b}``, ``${..a}``, ``${a[0].b}``: an interpolation that names a key and calls no resolver.
PLAIN_REFERENCE = re.compile(r"\$\{\s*\.*[\w\-\[\]]+(?:\.[\w\-\[\]]+)*\s*\}")


class UntrustedCheckpoint(UserError):
    """A checkpoint's stored config names code outside drpose."""


def is_drpose_object(target: Any) -> bool:
    """``target`` is ``"drpose.<module>.<name>"`` naming a class defined in drpose (functions are refused:
    ``drpose.io.atomic_write_bytes`` with stored arguments would write any file)."""
    if not isinstance(target, str) or not target.startswith("drpose."):
        return False
    module_name, _, name = target.rpartition(".")
    if not all(part.isidentifier() for part in target.split(".")):
        return False
    try:
        module = importlib.import_module(module_name)
    except ImportError:
        return False
    obj = getattr(module, name, None)
    return isinstance(obj, type) and str(getattr(obj, "__module__", "")).startswith("drpose.")


def _targets(value: Any, where: str, cfg_root: bool) -> list[tuple[str, Any]]:
    """(location, target) of every ``_target_`` under ``value``."""
    found = []
    if isinstance(value, dict):
        for key, item in value.items():
            if cfg_root and key in RUN_SECTIONS:
                continue
            here = f"{where}.{key}" if where else str(key)
            if key == "_target_":
                found.append((here, item))
            else:
                found += _targets(item, here, cfg_root=False)
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            found += _targets(item, f"{where}[{i}]", cfg_root=False)
    return found


def check_targets(ckpt: dict[str, Any], path: str | Path) -> None:
    """Raise :class:`UntrustedCheckpoint` for the first stored ``_target_`` that is not drpose code, then for
    the first stored string that calls an OmegaConf resolver (:func:`check_interpolations`)."""
    hparams = ckpt.get("hyper_parameters")
    configs = [("cfg", ckpt.get("cfg"))]
    if isinstance(hparams, dict):
        configs += [("hyper_parameters", {k: v for k, v in hparams.items() if k != "cfg"}),
                    ("hyper_parameters.cfg", hparams.get("cfg"))]
    for name, cfg in configs:
        for where, target in _targets(cfg, "", cfg_root=name.endswith("cfg")):
            if not is_drpose_object(target):
                raise UntrustedCheckpoint(
                    f"checkpoint {path}: refusing {name}.{where} = {str(target)[:120]!r}: a checkpoint may only "
                    f"build drpose classes (drpose.*); nothing was loaded")
    check_interpolations(ckpt, path)


def calls_resolver(value: Any) -> bool:
    """``value`` is a string with an OmegaConf interpolation other than plain key references (``${a.b}``)."""
    return isinstance(value, str) and "${" in PLAIN_REFERENCE.sub("", value)


def _resolver_calls(value: Any, where: str) -> list[tuple[str, str]]:
    """(location, string) of every stored string that calls an OmegaConf resolver."""
    if isinstance(value, dict):
        return [hit for key, item in value.items() for hit in _resolver_calls(item, f"{where}.{key}")]
    if isinstance(value, (list, tuple)):
        return [hit for i, item in enumerate(value) for hit in _resolver_calls(item, f"{where}[{i}]")]
    return [(where, value)] if calls_resolver(value) else []


def check_interpolations(ckpt: dict[str, Any], path: str | Path) -> None:
    """Raise :class:`UntrustedCheckpoint` for the first stored config string that calls a resolver."""
    for name in ("cfg", "hyper_parameters"):
        for where, value in _resolver_calls(ckpt.get(name), name)[:1]:
            raise UntrustedCheckpoint(
                f"checkpoint {path}: refusing {where} = {value[:120]!r}: a stored config may not call OmegaConf "
                "resolvers (${name:...}; stored configs are resolved, only plain ${key} references pass); "
                "nothing was loaded")
