"""Registries mapping config names (``predictor=dcgct``, ``refiner=sgct_prm``) to classes."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from torch import nn

PREDICTORS: dict[str, type[nn.Module]] = {}
REFINERS: dict[str, type[nn.Module]] = {}


def _register(table: dict[str, type[nn.Module]], kind: str, name: str) -> Callable[[type], type]:
    def deco(cls: type) -> type:
        if name in table:
            raise KeyError(f"{kind} '{name}' is registered twice ({table[name].__name__}, {cls.__name__})")
        table[name] = cls
        return cls

    return deco


def register_predictor(name: str) -> Callable[[type], type]:
    """Class decorator: make a predictor available as ``predictor=<name>``."""
    return _register(PREDICTORS, "predictor", name)


def register_refiner(name: str) -> Callable[[type], type]:
    """Class decorator: make a refiner available as ``refiner=<name>``."""
    return _register(REFINERS, "refiner", name)


def _build(table: dict[str, type[nn.Module]], kind: str, name: str, kwargs: dict[str, Any]) -> nn.Module:
    import drpose.models  # noqa: F401  (importing the package registers every model)

    if name not in table:
        raise KeyError(f"unknown {kind} '{name}'; available: {sorted(table)}")
    return table[name](**kwargs)


def build_predictor(name: str, **kwargs: Any) -> nn.Module:
    """Instantiate a registered predictor: (B, 17, 2) normalised 2D -> (B, 17, 3) root-relative metres."""
    return _build(PREDICTORS, "predictor", name, kwargs)


def build_refiner(name: str, **kwargs: Any) -> nn.Module:
    """Instantiate a registered refiner: ``forward(y_t, y_bar, x, t) -> y0_hat``, all (B, 17, C)."""
    return _build(REFINERS, "refiner", name, kwargs)
