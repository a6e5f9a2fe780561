"""The run settings an entry point reads once from its config and passes down, typed: the ``sampler`` group
(conf/sampler/default.yaml) and the ``eval`` node (conf/eval.yaml, conf/train.yaml). Nothing below the entry
points reads ``cfg.sampler`` or ``cfg.eval``. The config files hold the defaults; a field a config leaves out
(train.yaml's ``eval`` has no ``split``) takes the default below."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from drpose.errors import UserError

SPLITS = ("test", "val")
CALIBRATE_MODES = ("stored", "fit", "none")
STOPS = ("last", "fit", "val")
NOISES = ("frame", "sequence")  # whose noise a refined pose draws (drpose.lit.drpose_module.noise_ids)


def _typed(cls: type, node: Mapping[str, Any], group: str) -> dict[str, Any]:
    """The node's values for ``cls``'s fields, cast to each field's type; unknown keys are refused."""
    names = {f.name: f for f in fields(cls)}
    unknown = sorted(set(node) - set(names))
    if unknown:
        raise UserError(f"{group}: unknown keys {unknown}; its options: {sorted(names)}")
    out = {}
    for key, value in node.items():
        kind = {"int": int, "float": float, "bool": bool, "str": str}[str(names[key].type)]
        if kind is bool and not isinstance(value, bool) or kind is int and isinstance(value, bool):
            raise UserError(f"{group}.{key}={value!r}: expected a {kind.__name__}")
        try:
            out[key] = kind(value)
        except (TypeError, ValueError):
            raise UserError(f"{group}.{key}={value!r}: expected a {kind.__name__}") from None
    return out


def _choice(group: str, key: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise UserError(f"{group}.{key}={value}: expected one of {', '.join(choices)}")


@dataclass(frozen=True)
class SamplerSettings:
    """How the refiner draws and steps its hypotheses: every field but ``stop`` and ``noise`` is a keyword of
    :func:`drpose.diffusion.refine.refine`; ``noise`` keys the noise by frame or by (clip, camera) sequence
    (:func:`drpose.lit.drpose_module.noise_ids`); ``stop`` is which DDIM step is reported
    (:mod:`drpose.evaluation.stopping_step`)."""

    method: str = "ddim"
    H: int = 10
    K: int = 1
    eta: float = 1.0
    flip: bool = True
    seed: int = 0
    chunk_rows: int = 65536
    precision: str = "fp32"
    compile: bool = False
    noise: str = "frame"
    stop: str = "last"

    @classmethod
    def from_config(cls, node: Mapping[str, Any]) -> SamplerSettings:
        out = cls(**_typed(cls, node, "sampler"))
        for key in ("H", "K", "chunk_rows"):
            if getattr(out, key) < 1:
                raise UserError(f"sampler.{key}={getattr(out, key)}: expected a number >= 1")
        _choice("sampler", "stop", out.stop, STOPS)
        _choice("sampler", "noise", out.noise, NOISES)
        return out

    def refine_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``DRPoseModule(sampler=...)`` and ``DRPoseModule.hypotheses``: those of
        :func:`drpose.diffusion.refine.refine` and ``noise``."""
        return {k: v for k, v in asdict(self).items() if k != "stop"}

    def with_changes(self, **changes: Any) -> SamplerSettings:
        return replace(self, **changes)


@dataclass(frozen=True)
class EvalSettings:
    """What one evaluation scores and writes (conf/eval.yaml ``eval``; train.py's final test uses the same)."""

    split: str = "test"  # test | val
    per_step: bool = False  # every DDIM step's curve in results.json
    calibrate: str = "stored"  # stored | fit | none (docs/uncertainty.md)
    spread: str = "hypotheses+flip"  # the sigma a fitted calibration scales
    figures: int = 0  # pose figures of evenly spaced rows
    select: str = "best"  # train.py: which epoch of each stage is kept (best | last)
    smooth: str = "none"  # the smoothed baseline: none | fit (eval.split=val) | val (drpose.evaluation.smoothing_step)
    smooth_causal: bool = False  # choose among causal smoothers only (One-Euro forward)
    sampler: SamplerSettings = SamplerSettings()

    @classmethod
    def from_config(cls, node: Mapping[str, Any] | None, sampler: Mapping[str, Any]) -> EvalSettings:
        """The ``eval`` node with the ``sampler`` group of the same config."""
        out = cls(**_typed(cls, node or {}, "eval"), sampler=SamplerSettings.from_config(sampler))
        _choice("eval", "split", out.split, SPLITS)
        _choice("eval", "calibrate", out.calibrate, CALIBRATE_MODES)
        _choice("eval", "select", out.select, ("best", "last"))
        _choice("eval", "smooth", out.smooth, ("none", "fit", "val"))
        if out.calibrate == "fit" and out.split != "val":
            raise UserError(f"eval.calibrate=fit fits on the validation split only: add eval.split=val (got {out.split})")
        return out
