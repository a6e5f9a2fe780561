"""``python eval.py ckpt_path=...``: the initial predictor and every reduction of the refined hypotheses,
on the test split, written to ``results.json`` (docs/method.md#reductions-and-metrics,
docs/method.md#evaluation-protocol)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import hydra
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

import drpose.cli.hydra_config  # noqa: F401  (registers resolvers)
from drpose.checkpoints.stored import read_checkpoint
from drpose.cli.config_checks import check_data_files
from drpose.cli.user_errors import reports_override_errors, reports_user_errors
from drpose.errors import UserError
from drpose.evaluation.test_run import run_test
from drpose.lit.loading import load_drpose
from drpose.locations import conf_dir
from drpose.settings import EvalSettings

FROM_CKPT = "_from_ckpt_"


def data_config(cfg: DictConfig, stored: dict[str, Any]) -> dict[str, Any]:
    """The checkpoint's data config with the command line's non-null data.* values, or the chosen group."""
    chosen = OmegaConf.to_container(cfg.data, resolve=True)
    if not chosen.pop(FROM_CKPT, False):
        return chosen
    merged = dict(stored)
    for key, value in chosen.items():
        if value is None:
            continue
        if key not in merged:
            raise UserError(f"data.{key} is not an option of the checkpoint's dataset ({merged.get('_target_')}); "
                            f"its options: {sorted(k for k in merged if not k.startswith('_'))}")
        merged[key] = value
    return merged


# The keys that decide which rows form a dataset's validation split (and which were trained on).
SPLIT_KEYS = ("_target_", "train_subjects", "val_subjects", "val_clip_every", "skip_actions")


def check_validation_split(data_cfg: dict[str, Any], stored: dict[str, Any], path: Path) -> None:
    """eval.split=val must read the validation split the checkpoint was trained and selected with: another
    one (``data=cmu`` on a checkpoint of the held-out-person recipe) may hold frames it was trained on."""
    differ = [k for k in SPLIT_KEYS if data_cfg.get(k) != stored.get(k)]
    if differ:
        mine = ", ".join(f"{k}={data_cfg.get(k)!r}" for k in differ)
        theirs = ", ".join(f"{k}={stored.get(k)!r}" for k in differ)
        raise UserError(f"eval.split=val: this data config's validation split ({mine}) is not the one {path} was "
                        f"trained with ({theirs}), so it may hold training frames; leave data= out (the checkpoint's "
                        f"data config) or set the same keys")


def evaluate(cfg: DictConfig) -> dict[str, Any]:
    settings = EvalSettings.from_config(cfg.eval, cfg.sampler)
    ckpt = read_checkpoint(cfg.ckpt_path)  # the one read of the checkpoint
    module, stored = load_drpose(ckpt)
    data_cfg = data_config(cfg, stored["data"])
    if settings.split == "val":
        check_validation_split(data_cfg, stored["data"], ckpt.path)
    check_data_files(data_cfg)  # a wrong data.root: one error line, before Lightning prints anything
    dm = instantiate(data_cfg)
    return run_test(module, dm, ckpt, settings, cfg, Path(cfg.paths.output_dir), extra={"data": data_cfg})


@reports_override_errors("eval")  # an override Hydra cannot apply: one error line
@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="eval")
@reports_user_errors
def main(cfg: DictConfig) -> float | None:
    return objective(evaluate(cfg))


def objective(results: dict[str, Any]) -> float | None:
    """What eval.py returns to Hydra (an optimising sweeper minimises it): the J-Agg (or initial) MPJPE only
    when the validation split was evaluated (eval.split=val); None for the test split."""
    if results["split"] != "val":
        return None
    return results.get("j_agg/mpjpe", results.get("initial/mpjpe"))


if __name__ == "__main__":
    main()
