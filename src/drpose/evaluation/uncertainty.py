"""Calibrated uncertainty in the evaluation: the ``uncertainty/*`` results of a test pass, and the
calibration fitted on the validation split (after stage 2, or by ``eval.py eval.split=val eval.calibrate=fit``)
and stored in ``refiner.ckpt`` (the entry format: :mod:`drpose.checkpoints.calibration`; docs/uncertainty.md)."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig

from drpose.checkpoints.calibration import entry_key, store_calibration, stored_calibration
from drpose.checkpoints.stored import StoredCheckpoint, read_checkpoint, read_stored
from drpose.errors import UserError
from drpose.evaluation.test_pass import evaluation_pass
from drpose.io import atomic_write_npz
from drpose.lit.loading import load_drpose
from drpose.metrics.calibration import choose_calibration
from drpose.metrics.uncertainty import DEFAULT_SPREAD, SPREAD_DEFINITIONS, spread_sigma, summarize
from drpose.settings import EvalSettings, SamplerSettings

log = logging.getLogger("drpose")


def definition(spread: str) -> str:
    """``uncertainty/definition`` of a spread (docs/uncertainty.md#predictive-distribution)."""
    return (f"per non-root joint, a distribution of the error radius around j_agg of scale sigma = scale x "
            f"{SPREAD_DEFINITIONS[spread]}: isotropic 3D Gaussian (chi-3 radius), or with a radius map the validation "
            f"quantiles of err / sigma; ECE: quantile calibration over p = 0.01..0.99 of the PIT")


def with_spread(arrays: dict[str, torch.Tensor], spread: str) -> dict[str, torch.Tensor]:
    """UncertaintyMetric arrays with ``sigma``: the predictive sigma of ``spread`` (its raw, uncalibrated value)."""
    return {**arrays, "sigma": spread_sigma(arrays["sigma_hypotheses"], arrays["sigma_flip"], spread)}


def fit_entry(arrays: dict[str, torch.Tensor], sampler: dict[str, Any], split: str, spread: str) -> dict[str, Any]:
    """A checkpoint calibration entry of ``spread`` fitted on these validation arrays (see the module docstring)."""
    if split != "val":
        raise ValueError(f"a calibration is fitted on the validation split only, not on '{split}'")
    fit = choose_calibration(with_spread(arrays, spread)["sigma"], arrays["error"])
    return {**fit, "spread": spread, "H": int(sampler["H"]), "K": int(sampler["K"]),
            "method": str(sampler.get("method", "ddim")), "eta": float(sampler.get("eta", 1.0)), "split": split}


def has_uncertainty(evaluator: Any) -> bool:
    metric = getattr(evaluator, "uncertainty", None)
    return metric is not None and metric.update_called


@dataclass
class UncertaintyReport:
    """The uncertainty of one test pass: ``keys`` (the ``uncertainty/*`` results), the per-joint ``arrays``
    and ``summary`` they came from (figures, ``uncertainty.npz``), the applied ``scale`` and, for
    ``eval.calibrate=fit``, the ``fitted`` calibration entry (stored by the caller)."""

    keys: dict[str, Any]
    arrays: dict[str, torch.Tensor]
    summary: dict[str, Any]
    scale: torch.Tensor | None
    root: int
    fitted: dict[str, Any] | None = None


def uncertainty_report(evaluator: Any, calibration: dict[str, Any] | None, settings: EvalSettings,
                       sampler: SamplerSettings) -> UncertaintyReport | None:
    """The uncertainty of this eval (None for H = 1) from the test pass's ``evaluator``, with the calibration of
    ``eval.calibrate`` (``calibration``: the checkpoint's).

    ``stored`` applies the checkpoint's calibration for this K (scale 1 and a warning if it has none);
    ``fit`` (with ``eval.split=val`` only) fits one on this split and reports it in-sample; ``none`` uses scale 1.
    """
    mode = settings.calibrate
    if not has_uncertainty(evaluator):
        if mode == "fit":
            raise UserError("eval.calibrate=fit needs the refined hypotheses: a refiner checkpoint and sampler.H >= 2")
        return None
    parts = evaluator.uncertainty.compute()
    kwargs = sampler.refine_kwargs()
    spread = settings.spread  # fitted, and used without a stored calibration
    keys: dict[str, Any] = {}
    fitted = None
    if mode == "fit":
        fitted = fit_entry(parts, kwargs, settings.split, spread)
        scale, radius_map, spread, _ = stored_calibration({entry_key(kwargs): fitted}, kwargs)
        note = f"{fitted['kind']} of the {spread} spread, fitted on these poses (in-sample)"
        keys["uncertainty/fit"] = fitted
    elif mode == "stored":
        scale, radius_map, stored_spread, note = stored_calibration(calibration, kwargs)
        if scale is None:
            log.warning("uncertainty: %s, so uncertainty/ece equals uncertainty/ece_raw", note)
        spread = stored_spread or spread
    else:
        scale, radius_map, note = None, None, "none: eval.calibrate=none (scale 1)"
    arrays = with_spread(parts, spread)
    # The spread's two parts alone, uncalibrated, as baselines of the ranking (Spearman, AUSE).
    baselines = {"root_distance": arrays["root_distance"], "hypotheses": arrays["sigma_hypotheses"],
                 "flip": arrays["sigma_flip"]}
    res = summarize(arrays["sigma"], arrays["error"], 1.0 if scale is None else scale, baselines=baselines,
                    radius_map=radius_map)
    keys.update({f"uncertainty/{k}": v for k, v in res.items() if isinstance(v, float)})
    keys["uncertainty/scale"] = None if scale is None else [float(s) for s in scale]
    keys["uncertainty/radius_map"] = None if radius_map is None else [float(q) for q in radius_map]
    keys["uncertainty/calibration"] = note
    keys["uncertainty/spread"] = spread
    keys["uncertainty/definition"] = definition(spread)
    return UncertaintyReport(keys, arrays, res, scale, evaluator.uncertainty.root, fitted)


def write_uncertainty(report: UncertaintyReport, run_dir: Path, loggers: list[Any], split: str) -> None:
    """``figures/reliability.png``, ``figures/sparsification.png`` and ``uncertainty.npz`` (per non-root joint
    of each row: ``sigma``, ``error``, ``root_distance`` in mm, ``row``, the applied ``scale``, the ``joints``
    indices and the ``spread``)."""
    arrays, scale = report.arrays, report.scale
    save_uncertainty_figures(report.summary, arrays, scale, Path(run_dir) / "figures", loggers, split)
    atomic_write_npz(Path(run_dir) / "uncertainty.npz", {
        **{k: v.numpy() for k, v in arrays.items()},
        "scale": (torch.ones(arrays["sigma"].shape[1]) if scale is None else scale).numpy(),
        "joints": [j for j in range(arrays["sigma"].shape[1] + 1) if j != report.root],
        "spread": report.keys["uncertainty/spread"],
    })


def save_uncertainty_figures(res: dict[str, Any], arrays: dict[str, torch.Tensor], scale: torch.Tensor | None,
                             folder: Path, loggers: list[Any], split: str) -> list[Path]:
    """reliability.png and sparsification.png (with the root-distance baseline, and the hypotheses' spread alone
    when the applied spread adds the flip term) in ``folder`` and to W&B."""
    from drpose.metrics.uncertainty import sparsification
    from drpose.vis import uncertainty as vu

    folder.mkdir(parents=True, exist_ok=True)
    rel, spa = folder / "reliability.png", folder / "sparsification.png"
    vu.plot_reliability(res["levels"], res["observed_raw"], res["observed"], res["ece_raw"], res["ece"], rel,
                        title=f"reliability ({split}, {arrays['error'].numel()} joints)")
    sp = res["sparsification"]
    others = {"distance from the root": arrays["root_distance"]}
    if not torch.equal(arrays["sigma"], arrays["sigma_hypotheses"]):
        others["hypotheses' spread alone"] = arrays["sigma_hypotheses"]
    curves = {name: sparsification(arrays["error"], value)["curve"] for name, value in others.items()}
    vu.plot_sparsification(sp["fraction"], sp["curve"], sp["oracle"], res["ause"], spa, baselines=curves,
                           title=f"sparsification ({split})")
    for lg in loggers:
        if hasattr(lg, "log_image"):
            lg.log_image(key="test/uncertainty", images=[str(rel), str(spa)], caption=[rel.stem, spa.stem])
    return [rel, spa]


def calibrate_after_training(ckpt: StoredCheckpoint, cfg: DictConfig, sampler: SamplerSettings,
                             run_dir: Path) -> StoredCheckpoint:
    """Fit a calibration on the validation split for each K of ``calibration.K`` (at ``calibration.H``) and
    store it in the checkpoint's file; returns the checkpoint as now stored."""
    ccfg = cfg.get("calibration") or {}
    ks = [int(k) for k in (ccfg.get("K") or [])]
    sampler = sampler.with_changes(H=int(ccfg.get("H") or sampler.H))  # the H the calibration is fitted for
    if not ks or sampler.H < 2:
        log.info("no calibration fitted (calibration.K=%s, sampler.H=%s)", ks, sampler.H)
        return ckpt
    spread = str(ccfg.get("spread") or DEFAULT_SPREAD)
    limit = ccfg.get("limit")
    if cfg.data.get("limit") is not None:
        limit = min(int(cfg.data.limit), int(limit)) if limit is not None else int(cfg.data.limit)
    dm = instantiate(cfg.data, limit=limit)
    if not dm.has_split("val"):
        log.warning("no validation split: refiner.ckpt stores no calibration, so evals report ece = ece_raw")
        return ckpt
    module, _ = load_drpose(ckpt)
    entries, is_zero = {}, True
    for k in ks:
        kwargs = sampler.with_changes(K=k).refine_kwargs()
        evaluation, trainer = evaluation_pass(module, dm, cfg, run_dir, "val", kwargs)
        is_zero = trainer.is_global_zero
        entry = entries[f"K{k}"] = fit_entry(evaluation.evaluator.uncertainty.compute(), kwargs, "val", spread)
        log.info("calibration K=%d of the %s spread on %d validation poses: %s, scale %s", k, spread,
                 entry["n_poses"], entry["kind"], [round(s, 2) for s in entry["scale"]])
    if not is_zero:  # rank zero writes the file; the others read what it wrote
        return read_checkpoint(ckpt.path)
    return read_stored(store_calibration(ckpt.raw, ckpt.path, entries), ckpt.path)
