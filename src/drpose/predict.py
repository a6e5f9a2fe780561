"""``python predict.py input=<keypoints> ckpt_path=...``: 3D poses (and hypotheses) for a user's 2D keypoints.

Output ``.npz`` (camera frame, millimetres, root-relative, Human3.6M-17 order in ``joint_names``):
``pose_3d`` (N, 17, 3) the refined pose, ``initial`` (N, 17, 3) the predictor's, ``hypotheses`` (N, H, 17, 3),
``spread`` (N, 17) mean distance of the hypotheses from their mean per joint (mm; 0 for H = 1),
``root`` (N, 3) the estimated camera-frame root (mm), ``valid`` (N,) and ``missing`` (N, 17) from the
missing-keypoint policy (docs/keypoints.md): invalid frames are still predicted, but flagged.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

import drpose.config  # noqa: F401  (registers resolvers)
from drpose.diffusion.reduction import aggregate_jpma, average
from drpose.geometry.skeleton import JOINT_NAMES
from drpose.inference.keypoints import Intrinsics, fill_missing, load_keypoints, normalize_for_model
from drpose.inference.root import estimate_root
from drpose.io import atomic_write_npz
from drpose.locations import conf_dir
from drpose.runner import load_drpose

log = logging.getLogger("drpose")
# Human3.6M's cameras have f ~ 1.15 x image width; the lifter was trained on that field of view.
DEFAULT_FOCAL_PER_WIDTH = 1.15


def camera_for(kp, cfg: DictConfig) -> np.ndarray:
    """The user's camera vector: config, else the file's intrinsics, else the documented default."""
    if cfg.focal_length is not None:
        intr = Intrinsics(tuple(cfg.focal_length), tuple(cfg.center or (kp.width / 2, kp.height / 2)))
    elif kp.intrinsics is not None:
        intr = kp.intrinsics
    else:
        f = DEFAULT_FOCAL_PER_WIDTH * kp.width
        intr = Intrinsics((f, f), (kp.width / 2, kp.height / 2))
        log.warning("no camera intrinsics given: assuming f = %.0f px (1.15 x width), centre at the image centre", f)
    return intr.camera_vector(kp.width, kp.height)


def predict(cfg: DictConfig) -> dict[str, np.ndarray]:
    module, _ = load_drpose(cfg.ckpt_path)
    module = module.to(cfg.device)
    kp = load_keypoints(cfg.input, layout=cfg.layout, width=cfg.width, height=cfg.height)
    filled = fill_missing(kp.xy, kp.conf, threshold=cfg.conf_threshold, max_missing_share=cfg.max_missing_share)
    n = len(kp)
    if (~filled.valid).any():
        log.warning("%d of %d frames have too many missing joints: predicted but flagged valid=False", (~filled.valid).sum(), n)
    dev = torch.device(cfg.device)
    x = torch.as_tensor(normalize_for_model(filled.xy, kp.width, kp.height), device=dev)  # (N, 17, 2)
    camera = torch.as_tensor(camera_for(kp, cfg), device=dev).expand(n, -1)  # (N, 9)
    weights = torch.as_tensor(~filled.missing, dtype=torch.float32, device=dev)
    initial = module.initial(x)  # (N, 17, 3) metres
    root = estimate_root(initial, x, camera, weights)  # (N, 3)
    batch = {"pose_2d": x, "index": torch.arange(n, device=dev), "root": root, "camera": camera}
    if module.refiner is None:
        hyps = initial[:, None]
    else:
        hyps, _ = module.hypotheses(batch, initial, **OmegaConf.to_container(cfg.sampler, resolve=True))
    refined = aggregate_jpma(hyps, x, root, camera) if cfg.reduction == "aggregate" else average(hyps)
    spread = (hyps - hyps.mean(1, keepdim=True)).norm(dim=-1).mean(1)  # (N, 17)
    mm = lambda t: (t.detach().cpu().double() * 1000.0).numpy().astype(np.float32)  # noqa: E731
    return {
        "pose_3d": mm(refined), "initial": mm(initial), "hypotheses": mm(hyps), "spread": mm(spread),
        "root": mm(root), "valid": filled.valid, "missing": filled.missing,
        "joint_names": np.array(JOINT_NAMES), "frame_ids": np.array([str(f) for f in kp.frame_ids] or np.arange(n).astype(str)),
        "reduction": np.array(cfg.reduction if module.refiner is not None else "initial"),
    }


def write_outputs(out: dict[str, np.ndarray], cfg: DictConfig, run_dir: Path) -> Path:
    path = Path(cfg.output)
    path = path if path.is_absolute() else run_dir / path
    atomic_write_npz(path, out)  # plain arrays: loads without pickle
    from drpose import vis

    valid = np.flatnonzero(out["valid"])
    if cfg.figure and len(valid):
        i = int(valid[len(valid) // 2])
        vis.plot_poses_3d(initial=out["initial"][i] / 1000, refined=out["pose_3d"][i] / 1000,
                          hypotheses=out["hypotheses"][i] / 1000, title=f"frame {out['frame_ids'][i]}",
                          path=path.with_suffix(".png"))
    if cfg.animate:
        vis.animate_poses(out["pose_3d"] / 1000, path.with_suffix(".gif"), fps=cfg.fps)
    return path


@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="predict")
def main(cfg: DictConfig) -> Any:
    out = predict(cfg)
    path = write_outputs(out, cfg, Path(cfg.paths.output_dir))
    log.info("wrote %s (%d frames, %d hypotheses)", path, len(out["pose_3d"]), out["hypotheses"].shape[1])
    return str(path)


if __name__ == "__main__":
    main()
