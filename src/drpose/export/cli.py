"""``drpose-export ckpt_path=... format=onnx``: write a checkpoint's sampler as graphs a runtime executes."""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import hydra
import torch
from omegaconf import DictConfig

import drpose.cli.hydra_config  # noqa: F401  (registers resolvers)
from drpose.checkpoints.stored import read_checkpoint
from drpose.cli.user_errors import reports_override_errors, reports_user_errors
from drpose.errors import UserError
from drpose.export.graphs import export_onnx
from drpose.export.onnx_runner import META_FILE, OnnxSampler
from drpose.io import atomic_write_json
from drpose.lit.common import window_of
from drpose.lit.drpose_module import DRPoseModule
from drpose.lit.loading import load_drpose
from drpose.locations import conf_dir

log = logging.getLogger("drpose")
FORMATS: dict[str, Callable[..., dict[str, str]]] = {"onnx": export_onnx}


def check_exported(module: DRPoseModule, folder: Path, poses: int, H: int = 2, K: int = 2) -> dict[str, Any]:
    """Eager ``DRPoseModule.hypotheses`` against the exported runner on ``poses`` random 2D poses."""
    x = 0.3 * torch.randn(poses, 17, 2, generator=torch.Generator().manual_seed(0))
    ids = torch.arange(poses)
    seed = int(module.sampler["seed"])
    with torch.inference_mode():
        initial = module.initial(x)
        eager, _ = module.hypotheses({"pose_2d": x, "index": ids}, initial, H=H, K=K, flip=True, seed=seed,
                                     precision="fp32")
    runner = OnnxSampler(folder)
    init_rt = runner.initial(x.numpy())
    hyps = runner.hypotheses(x.numpy(), init_rt, ids.numpy(), H=H, K=K, eta=float(module.sampler["eta"]), seed=seed)
    return {"poses": poses, "H": H, "K": K, "initial_max_abs_mm": float((torch.from_numpy(init_rt) - initial).abs().max()) * 1e3,
            "hypotheses_max_abs_mm": float((torch.from_numpy(hyps) - eager).abs().max()) * 1e3}


def export(cfg: DictConfig) -> dict[str, Any]:
    """Export ``cfg.ckpt_path`` in ``cfg.format`` into ``cfg.out_dir``; returns the sampler.json content."""
    if cfg.format not in FORMATS:
        raise UserError(f"format={cfg.format}: unknown export format; available: {sorted(FORMATS)}")
    ckpt = read_checkpoint(cfg.ckpt_path)
    path = ckpt.path
    module, stored = load_drpose(ckpt)
    if module.refiner is None:
        raise UserError(f"ckpt_path={path}: a predictor-only checkpoint; the exported sampler needs a refiner")
    if module.condition != "flip_mean":
        raise UserError(f"ckpt_path={path}: refiner.condition={module.condition}; the exported graphs condition on "
                        "the flip-averaged pose (refiner.condition=flip_mean) only")
    windowed = [f"its {name} reads windows of frames" for name, m in (("predictor", module.predictor),
                                                                      ("refiner", module.refiner)) if window_of(m) > 1]
    if windowed:
        raise UserError(f"ckpt_path={path}: {' and '.join(windowed)}; the exported graphs take one frame's 2D "
                        "(B, 17, 2): export a single-frame checkpoint (docs/temporal.md, \"Not yet wired\")")
    folder = Path(cfg.out_dir or cfg.paths.output_dir)
    files = FORMATS[cfg.format](module.predictor.eval(), module.refiner.eval(), folder, opset=int(cfg.opset))
    meta = {"format": cfg.format, "checkpoint": str(path), "files": {k: Path(v).name for k, v in files.items()},
            "diffusion": stored["diffusion"], "sampler": stored["sampler"], "predictor": stored["predictor"]["name"],
            "refiner": stored["refiner"]["name"], "opset": int(cfg.opset), "torch": torch.__version__}
    atomic_write_json(folder / META_FILE, meta)
    if int(cfg.check_poses) > 0:
        meta["check"] = check_exported(module, folder, int(cfg.check_poses))
        atomic_write_json(folder / META_FILE, meta)
        log.info("exported vs eager on %d poses: max difference %.2e mm", cfg.check_poses,
                 meta["check"]["hypotheses_max_abs_mm"])
    log.info("wrote %s into %s", ", ".join(Path(v).name for v in files.values()), folder)
    return meta


@reports_override_errors("export")  # an override Hydra cannot apply: one error line
@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="export")
@reports_user_errors
def main(cfg: DictConfig) -> None:
    export(cfg)


if __name__ == "__main__":
    main()
