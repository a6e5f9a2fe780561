"""Calibrated uncertainty in the entry points: the ``uncertainty/*`` results of an eval, the calibration
fitted on the validation split (after stage 2, or by ``eval.py eval.split=val eval.calibrate=fit``),
and its storage in ``refiner.ckpt`` (docs/uncertainty.md).

A checkpoint's ``calibration`` is ``{"K<K>": entry}``, one entry per number of sampling steps K (the
spread grows with K), each of plain floats, ints, strings and lists (loads with ``weights_only=True``):
``kind``, ``spread`` (the sigma it scales, a key of :data:`~drpose.metrics.uncertainty.SPREADS`; absent in
entries written before it existed, read as ``hypotheses``), ``scale`` (one float per non-root joint),
``radius_map`` (the knots of the error shape, or None for chi-3; absent in entries written before it existed),
``H``, ``K``, ``method``, ``eta``, ``split``, ``n_poses``, ``folds`` and ``heldout`` (held-out validation ECE,
and NLL, of every candidate fit).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from drpose.checkpoint import load_checkpoint, save_checkpoint
from drpose.io import atomic_write_npz
from drpose.loading import load_drpose
from drpose.metrics.calibration import choose_calibration
from drpose.metrics.uncertainty import (
    DEFAULT_SPREAD,
    SPREAD_DEFINITIONS,
    SPREAD_OF_OLD_ENTRIES,
    error_radius,
    flip_sigma,
    hypothesis_sigma,
    spread_sigma,
    summarize,
)
from drpose.trainers import evaluation_pass

log = logging.getLogger("drpose")
CALIBRATE_MODES = ("stored", "fit", "none")
def definition(spread: str) -> str:
    """``uncertainty/definition`` of a spread (docs/uncertainty.md#predictive-distribution)."""
    return (f"per non-root joint, a distribution of the error radius around j_agg of scale sigma = scale x "
            f"{SPREAD_DEFINITIONS[spread]}: isotropic 3D Gaussian (chi-3 radius), or with a radius map the validation "
            f"quantiles of err / sigma; ECE: quantile calibration over p = 0.01..0.99 of the PIT")


RADIUS_P = 0.9  # predict.py's uncertainty_radius90: the radius that holds the truth with probability 0.9


def entry_key(sampler: dict[str, Any]) -> str:
    return f"K{int(sampler['K'])}"


def stored_calibration(calibration: dict[str, Any] | None, sampler: dict[str, Any]
                       ) -> tuple[torch.Tensor | None, torch.Tensor | None, str | None, str]:
    """The stored (J-1,) scale, radius map (None: chi-3) and spread for the sampler's K and a description, or
    (None, None, None, why there is none)."""
    key = entry_key(sampler)
    if not calibration:
        return None, None, None, "none: the checkpoint stores no calibration (scale 1)"
    entry = calibration.get(key)
    if entry is None:
        why = f"none: the checkpoint stores calibrations for {sorted(calibration)}, not {key} (scale 1)"
        return None, None, None, why
    for name in ("H", "method", "eta"):  # entries written before the sampler.method rename lack "method"
        if name in sampler and name in entry and entry[name] != sampler[name]:
            log.warning("calibration %s was fitted with %s=%s, this eval uses %s=%s", key, name, entry.get(name), name, sampler[name])
    radius_map = entry.get("radius_map")
    spread = entry.get("spread", SPREAD_OF_OLD_ENTRIES)
    return (torch.tensor(entry["scale"], dtype=torch.float64),
            None if radius_map is None else torch.tensor(radius_map, dtype=torch.float64), spread,
            f"{entry['kind']} of the {spread} spread, fitted on {entry['n_poses']} {entry['split']} poses at "
            f"H={entry['H']}, K={entry['K']}")


def with_spread(arrays: dict[str, torch.Tensor], spread: str) -> dict[str, torch.Tensor]:
    """UncertaintyMetric arrays with ``sigma``: the predictive sigma of ``spread`` (its raw, uncalibrated value)."""
    return {**arrays, "sigma": spread_sigma(arrays["sigma_hypotheses"], arrays["sigma_flip"], spread)}


def joint_uncertainty(hyps: torch.Tensor, flip_gap: torch.Tensor, calibration: dict[str, Any] | None,
                      sampler: dict[str, Any], root: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Calibrated per-joint uncertainty of hypotheses (B, H >= 2, J, 3) with the predictor's flip-pass gap
    (B, J, 3), in their units: (sigma, radius90), each (B, J): the stored scale for the sampler's K times the
    sigma of the stored spread, and the radius of the ball that holds the truth with probability 0.9 under the
    stored shape (without a calibration: scale 1, chi-3, the default spread and a warning; root: 0)."""
    scale, radius_map, spread, note = stored_calibration(calibration, sampler)
    if scale is None:
        log.warning("uncertainty is the raw %s spread: %s", DEFAULT_SPREAD, note)
        scale, spread = torch.ones(hyps.shape[2] - 1, dtype=torch.float64), DEFAULT_SPREAD
    sigma = spread_sigma(hypothesis_sigma(hyps), flip_sigma(flip_gap), spread)  # (B, J)
    joints = [j for j in range(sigma.shape[1]) if j != root]
    out = torch.zeros_like(sigma)
    out[:, joints] = sigma[:, joints] * scale.to(sigma)
    return out, error_radius(out, RADIUS_P, radius_map)


def fit_entry(arrays: dict[str, torch.Tensor], sampler: dict[str, Any], split: str, spread: str) -> dict[str, Any]:
    """A checkpoint calibration entry of ``spread`` fitted on these validation arrays (see the module docstring)."""
    if split != "val":
        raise ValueError(f"a calibration is fitted on the validation split only, not on '{split}'")
    fit = choose_calibration(with_spread(arrays, spread)["sigma"], arrays["error"])
    return {**fit, "spread": spread, "H": int(sampler["H"]), "K": int(sampler["K"]),
            "method": str(sampler.get("method", "ddim")), "eta": float(sampler.get("eta", 1.0)), "split": split}


def store_calibration(src: str | Path, dst: str | Path, entries: dict[str, dict[str, Any]]) -> Path:
    """Write checkpoint ``src`` to ``dst`` with ``entries`` added to (replacing same-K) its calibration."""
    ckpt = load_checkpoint(src)
    ckpt["calibration"] = {**(ckpt.get("calibration") or {}), **entries}
    save_checkpoint(ckpt, dst)
    return Path(dst)


def has_uncertainty(evaluator: Any) -> bool:
    metric = getattr(evaluator, "uncertainty", None)
    return metric is not None and metric.update_called


def uncertainty_results(evaluator: Any, calibration: dict[str, Any] | None, cfg: DictConfig, run_dir: Path,
                        loggers: list[Any], checkpoint: str | None, is_zero: bool) -> dict[str, Any]:
    """The ``uncertainty/*`` keys of this eval (none for H = 1) from the test pass's ``evaluator``, with the
    calibration of ``eval.calibrate`` (``calibration``: the checkpoint's).

    ``stored`` applies the checkpoint's calibration for this K (scale 1 and a warning if it has none);
    ``fit`` (with ``eval.split=val`` only) fits one on this split, reports it in-sample and writes
    ``<run>/checkpoints/refiner/refiner.ckpt`` = the input checkpoint with it added; ``none`` uses scale 1.
    Rank zero also writes ``figures/reliability.png``, ``figures/sparsification.png`` and
    ``uncertainty.npz`` (per non-root joint of each row: ``sigma``, ``error``, ``root_distance`` in mm,
    ``row``, the applied ``scale`` and the ``joints`` indices).
    """
    mode = str(cfg.eval.get("calibrate", "stored"))
    if mode not in CALIBRATE_MODES:
        raise ValueError(f"eval.calibrate={mode}: expected one of {CALIBRATE_MODES}")
    if not has_uncertainty(evaluator):
        if mode == "fit":
            raise ValueError("eval.calibrate=fit needs the refined hypotheses: a refiner checkpoint and sampler.H >= 2")
        return {}
    parts = evaluator.uncertainty.compute()
    sampler = OmegaConf.to_container(cfg.sampler, resolve=True)
    split = str(cfg.eval.get("split", "test"))
    spread = str(cfg.eval.get("spread", DEFAULT_SPREAD))  # fitted, and used without a stored calibration
    out: dict[str, Any] = {}
    if mode == "fit":
        if split != "val":
            raise ValueError(f"eval.calibrate=fit fits on the validation split only: add eval.split=val (got {split})")
        entry = fit_entry(parts, sampler, split, spread)
        scale, radius_map, spread, _ = stored_calibration({entry_key(sampler): entry}, sampler)
        note = f"{entry['kind']} of the {spread} spread, fitted on these poses (in-sample)"
        out["uncertainty/fit"] = entry
        if is_zero and checkpoint is not None:
            dst = store_calibration(checkpoint, Path(run_dir) / "checkpoints" / "refiner" / "refiner.ckpt", {entry_key(sampler): entry})
            out["uncertainty/calibrated_checkpoint"] = str(dst)
            log.info("calibration %s (%s) stored in %s", entry_key(sampler), entry["kind"], dst)
    elif mode == "stored":
        scale, radius_map, stored_spread, note = stored_calibration(calibration, sampler)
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
    out.update({f"uncertainty/{k}": v for k, v in res.items() if isinstance(v, float)})
    out["uncertainty/scale"] = None if scale is None else [float(s) for s in scale]
    out["uncertainty/radius_map"] = None if radius_map is None else [float(q) for q in radius_map]
    out["uncertainty/calibration"] = note
    out["uncertainty/spread"] = spread
    out["uncertainty/definition"] = definition(spread)
    if is_zero:
        save_uncertainty_figures(res, arrays, scale, Path(run_dir) / "figures", loggers, split)
        atomic_write_npz(Path(run_dir) / "uncertainty.npz", {
            **{k: v.numpy() for k, v in arrays.items()},
            "scale": (torch.ones(arrays["sigma"].shape[1]) if scale is None else scale).numpy(),
            "joints": [j for j in range(arrays["sigma"].shape[1] + 1) if j != evaluator.uncertainty.root],
            "spread": spread,
        })
    return out


def save_uncertainty_figures(res: dict[str, Any], arrays: dict[str, torch.Tensor], scale: torch.Tensor | None,
                             folder: Path, loggers: list[Any], split: str) -> list[Path]:
    """reliability.png and sparsification.png (with the root-distance baseline, and the hypotheses' spread alone
    when the applied spread adds the flip term) in ``folder`` and to W&B."""
    from drpose import vis_uncertainty as vu
    from drpose.metrics.uncertainty import sparsification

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


def validation_arrays(module: Any, dm: Any, cfg: DictConfig, run_dir: Path,
                      sampler: dict[str, Any]) -> tuple[dict[str, torch.Tensor], bool]:
    """UncertaintyMetric arrays of the validation split under ``sampler`` (a test pass, nothing written),
    and whether this process is the global rank zero."""
    evaluation, trainer = evaluation_pass(module, dm, cfg, run_dir, "val", sampler)
    return evaluation.evaluator.uncertainty.compute(), trainer.is_global_zero


def calibrate_after_training(ckpt_path: Path, cfg: DictConfig, run_dir: Path) -> None:
    """Fit a calibration on the validation split for each K of ``calibration.K`` and store it in ``ckpt_path``."""
    ccfg = cfg.get("calibration") or {}
    ks = [int(k) for k in (ccfg.get("K") or [])]
    sampler = OmegaConf.to_container(cfg.sampler, resolve=True)
    sampler["H"] = int(ccfg.get("H") or sampler["H"])  # calibration.H: the H the calibration is fitted for
    if not ks or int(sampler["H"]) < 2:
        log.info("no calibration fitted (calibration.K=%s, sampler.H=%s)", ks, sampler["H"])
        return
    spread = str(ccfg.get("spread") or DEFAULT_SPREAD)
    limit = ccfg.get("limit")
    if cfg.data.get("limit") is not None:
        limit = min(int(cfg.data.limit), int(limit)) if limit is not None else int(cfg.data.limit)
    dm = instantiate(cfg.data, limit=limit)
    if not dm.has_split("val"):
        log.warning("no validation split: refiner.ckpt stores no calibration, so evals report ece = ece_raw")
        return
    module, _ = load_drpose(ckpt_path)
    entries, is_zero = {}, True
    for k in ks:
        arrays, is_zero = validation_arrays(module, dm, cfg, run_dir, {**sampler, "K": k})
        entry = entries[f"K{k}"] = fit_entry(arrays, {**sampler, "K": k}, "val", spread)
        log.info("calibration K=%d of the %s spread on %d validation poses: %s, scale %s", k, spread,
                 entry["n_poses"], entry["kind"], [round(s, 2) for s in entry["scale"]])
    if is_zero:
        store_calibration(ckpt_path, ckpt_path, entries)
