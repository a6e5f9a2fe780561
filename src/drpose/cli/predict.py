"""``python predict.py input=<photo | video | folder of images | keypoint file> ckpt_path=...``: 3D poses.

Photos, videos and folders of images go through the 2D detector (BlazePose, :mod:`drpose.inference.detector`;
``make install-detector``); keypoint files (``.json``/``.npy``/``.npz``, docs/keypoints.md) are read as they
are. Output ``.npz`` (camera frame, millimetres, root-relative, Human3.6M-17 order in ``joint_names``), one
entry per input frame: ``pose_3d`` (N, 17, 3) the refined pose, ``initial`` (N, 17, 3) the predictor's,
``hypotheses`` (N, H, 17, 3), ``spread`` (N, 17) mean distance of the hypotheses from their mean per joint
(mm; 0 for H = 1), ``uncertainty`` (N, 17, only for H >= 2) the calibrated per-joint sigma in mm (of the
stored calibration's spread: the hypotheses' and the predictor's flip passes' variance) and
``uncertainty_radius90`` (N, 17) the radius (mm) that holds the true joint with probability 0.9 under the
calibration (docs/uncertainty.md), ``root`` (N, 3) the estimated camera-frame root (mm), ``valid`` (N,) and ``missing``
(N, 17) from the missing-keypoint policy (docs/keypoints.md): invalid frames (no person found, too many
missing joints) are still predicted, but flagged. ``keypoints_2d`` (N, 17, 2) pixels and ``scores`` (N, 17)
are the 2D input in H36M-17 order before filling, ``image_size`` (N, 2) width and height, ``fps`` () the
video's frame rate (NaN when the input has none), ``input_kind`` () image | folder | video | keypoints,
``crop_origin`` (N, 2) and ``crop_size`` (N, 2) the virtual image the lifter saw, in pixels (the whole image,
or a crop around a small person: :mod:`drpose.inference.framing`). Detector input adds ``detected`` (N,),
``damaged`` (N,) (frames decoded only in part: flagged invalid) and BlazePose's own ``landmarks_33``
(N, 33, 2) and ``scores_33`` (N, 33).

A single-frame checkpoint lifts each frame alone; a temporal one (``predictor=tcn``) lifts each frame from
its window of the followed person's normalised 2D, built as training builds them (edge frames repeated):
a frame without the person ends the window's run (restart, no window reaches across a gap; the gap's
frames are a run of their own over their filled keypoints; with ``causal=true`` so are the first frames
where some joint has not been seen yet). The refiner is per frame either way, and
there is one output entry per input frame. ``causal=true`` (implied by a causal temporal checkpoint,
refused with a centred one) reads no future frame anywhere: missing joints hold their last seen value,
the framing's median is trailing and ``smooth=val`` needs a causal stored smoother
(:mod:`drpose.cli.predict_windows`; docs/keypoints.md, "Temporal checkpoints and causal=true").
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from omegaconf import DictConfig

import drpose.cli.hydra_config  # noqa: F401  (registers resolvers)
from drpose.checkpoints.calibration import joint_uncertainty
from drpose.checkpoints.files import resolve_checkpoint
from drpose.checkpoints.smooth_sidecar import read_smooth_choice
from drpose.checkpoints.stored import read_checkpoint
from drpose.cli.predict_windows import causal_mode, describe, model_frames
from drpose.cli.user_errors import reports_override_errors, reports_user_errors
from drpose.diffusion.reduction import aggregate_jpma, average
from drpose.errors import UserError
from drpose.geometry.skeleton import JOINT_NAMES
from drpose.inference import Intrinsics, fill_missing, load_keypoints
from drpose.inference.blazepose import blazepose33_to_h36m17
from drpose.inference.detector import Detections, detect, is_keypoint_file
from drpose.inference.framing import FRAMINGS, Framing, person_framing, whole_images
from drpose.inference.missing import fill_absent_frames
from drpose.inference.root import estimate_root
from drpose.inference.smoothing import at_rate, smooth_runs
from drpose.io import atomic_write_npz
from drpose.lit.common import window_of
from drpose.lit.loading import load_drpose
from drpose.locations import conf_dir
from drpose.settings import SamplerSettings
from drpose.threads import retune

log = logging.getLogger("drpose")
# Human3.6M's cameras have f ~ 1.15 x image width; the lifter was trained on that field of view.
DEFAULT_FOCAL_PER_WIDTH = 1.15


@dataclass
class Inputs2D:
    """One person's 2D keypoints per input frame, H36M-17 order, pixels (missing: conf 0 and xy 0)."""

    xy: np.ndarray  # (N, 17, 2)
    conf: np.ndarray  # (N, 17)
    sizes: np.ndarray  # (N, 2) width, height
    frame_ids: list[str]
    fps: float  # NaN when the input has no frame rate
    intrinsics: Intrinsics | None = None
    detections: Detections | None = None


def read_inputs(cfg: DictConfig) -> Inputs2D:
    """A keypoint file through the readers, anything else (photo, video, folder) through the detector."""
    if is_keypoint_file(cfg.input):
        try:
            kp = load_keypoints(cfg.input, layout=cfg.layout, width=cfg.width, height=cfg.height)
        except ValueError as err:  # every ValueError of the readers describes the user's file
            raise UserError(str(err)) from err
        sizes = np.tile([kp.width, kp.height], (len(kp), 1))
        ids = [str(f) for f in kp.frame_ids] or [str(i) for i in range(len(kp))]
        return Inputs2D(kp.xy, kp.conf, sizes, ids, math.nan, intrinsics=kp.intrinsics)
    for key in ("width", "height"):
        if cfg[key] is not None:
            raise UserError(f"{key}={cfg[key]} is for keypoint files; {cfg.input} gives its own image size")
    box = list(cfg.person_box) if cfg.person_box is not None else None
    det = detect(cfg.input, python=cfg.detector.python, box=box, progress=cfg.progress)
    xy, conf = blazepose33_to_h36m17(det.landmarks, det.visibility)
    absent = ~np.isfinite(xy).all(axis=-1)  # (N, 17) frames without a person
    xy[absent], conf[absent] = 0.0, 0.0
    return Inputs2D(xy, conf, det.sizes, det.frame_ids, det.fps, detections=det)


def camera_vectors(inp: Inputs2D, cfg: DictConfig, framing: Framing) -> np.ndarray:
    """(N, 9) camera vectors of the frames' virtual images (:mod:`drpose.inference.framing`): the config's
    intrinsics, else the file's, else the documented default, the principal point moved with the crop."""
    out = np.zeros((len(inp.xy), 9), dtype=np.float32)
    if cfg.focal_length is None and inp.intrinsics is None:
        log.warning("no camera intrinsics given: assuming f = 1.15 x image width, centre at the image centre")
    for i, (w, h) in enumerate(inp.sizes.tolist()):
        if cfg.focal_length is not None:
            intr = Intrinsics(tuple(cfg.focal_length), tuple(cfg.center or (w / 2, h / 2)))
        elif inp.intrinsics is not None:
            intr = inp.intrinsics
        else:
            f = DEFAULT_FOCAL_PER_WIDTH * w
            intr = Intrinsics((f, f), (w / 2, h / 2))
        out[i] = framing.camera_vector(i, intr)
    return out


def frame_people(xy: np.ndarray, inp: Inputs2D, cfg: DictConfig, causal: bool) -> Framing:
    """``framing=person``: virtual crops around small people (a 1 s running median of their size in a video,
    25 frames in a keypoint file, none across a folder's photos; trailing with ``causal``);
    ``framing=image``: the whole images."""
    if cfg.framing not in FRAMINGS:
        raise UserError(f"framing={cfg.framing}: expected one of {', '.join(FRAMINGS)}")
    if cfg.framing == "image":
        return whole_images(inp.sizes)
    kind = inp.detections.kind if inp.detections is not None else "keypoints"
    window = {"video": int(round(inp.fps)) if np.isfinite(inp.fps) else 25, "keypoints": 25}.get(kind, 1)
    return person_framing(xy, inp.sizes, window=window, causal=causal)


def lift(module: Any, frames: Any, x: torch.Tensor, camera: torch.Tensor, weights: torch.Tensor,
         sampler: SamplerSettings, cfg: DictConfig, seconds: dict[str, float], windows: Any = None) -> dict[str, torch.Tensor]:
    """Predictor, root and refiner over ``cfg.batch_size`` frames at a time (a progress bar over frames).

    ``frames``: what the predictor reads, sliced like ``x`` (N, 17, 2): ``x`` itself, or a temporal
    predictor's windows (:func:`drpose.cli.predict_windows.model_frames`); ``windows``: a window refiner's
    windows, sliced the same way (None for a single-frame refiner)."""
    from tqdm import tqdm

    parts: dict[str, list[torch.Tensor]] = {"initial": [], "root": [], "hyps": [], "refined": [], "flip_gap": []}
    bar = tqdm(total=len(x), desc="lifting", unit="frame", disable=not cfg.progress)
    for s in range(0, len(x), cfg.batch_size):
        sl = slice(s, s + cfg.batch_size)
        retune()  # threads=auto: the cores other processes left free (drpose.threads)
        start = time.perf_counter()
        initial, y_bar, y_bar_flipped, flip_gap = module.conditioning(frames[sl])  # (B, 17, 3) metres each
        root = estimate_root(initial, x[sl], camera[sl], weights[sl])  # (B, 3)
        seconds["lifter"] += time.perf_counter() - start
        start = time.perf_counter()
        if module.refiner is None:
            hyps = initial[:, None]
        else:  # global frame indices: the sampler's noise does not depend on the batching
            n = len(initial)
            one_sequence = torch.zeros(n, dtype=torch.int64, device=x.device)  # clip 0, camera 0 (sampler.noise)
            batch = {"pose_2d": x[sl], "index": torch.arange(s, s + n, device=x.device), "root": root,
                     "camera": camera[sl], "clip": one_sequence, "view": one_sequence}
            if windows is not None:
                batch["pose_2d_window"] = windows[sl]  # (B, T, 17, 2)
            hyps, _ = module.hypotheses(batch, y_bar, y_bar_flipped, **sampler.refine_kwargs())
        refined = aggregate_jpma(hyps, x[sl], root, camera[sl]) if cfg.reduction == "aggregate" else average(hyps)
        seconds["refiner"] += time.perf_counter() - start
        for k, v in zip(parts, (initial, root, hyps, refined, flip_gap)):
            parts[k].append(v)
        bar.update(len(initial))
    bar.close()
    return {k: torch.cat(v) for k, v in parts.items()}


def stored_smoother(cfg: DictConfig, ckpt: Any, fps: float, causal: bool) -> dict[str, Any] | None:
    """``smooth=val``: the checkpoint's validation-chosen smoother (drpose.evaluation.smoothing_step) at the
    input's frame rate (``cfg.fps`` when it has none), causal when ``causal`` is; ``smooth=none``: None."""
    if cfg.smooth == "none":
        return None
    if cfg.smooth != "val":
        raise UserError(f"smooth={cfg.smooth}: expected none or val (the smoother chosen with eval.smooth=fit)")
    choice = at_rate(read_smooth_choice(ckpt.path, ckpt.state_dict), float(fps) if np.isfinite(fps) else float(cfg.fps))
    if causal and not choice["causal"]:
        raise UserError(f"smooth=val with causal=true: the stored smoother ({choice['method']}) of {ckpt.path} was "
                        "chosen centred (it reads later frames): choose a causal one with eval.smooth=fit "
                        "eval.smooth_causal=true, or use smooth=none")
    return choice


def predict(cfg: DictConfig) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """The output arrays (module docstring) and the seconds spent per stage."""
    sampler = SamplerSettings.from_config(cfg.sampler)
    path = resolve_checkpoint(cfg.ckpt_path)  # a wrong path, a bad file or a causal mismatch fails before the detector
    ckpt = read_checkpoint(path)
    module, _ = load_drpose(ckpt)
    causal = causal_mode(cfg.causal, module.predictor, path, module.refiner)
    inp = read_inputs(cfg)
    smoother = stored_smoother(cfg, ckpt, inp.fps, causal)  # checked before the lifting
    module = module.to(cfg.device)
    if inp.detections is not None:  # BlazePose places hidden joints too: only frames without a person are filled
        filled = fill_absent_frames(inp.xy, inp.conf, inp.detections.detected, threshold=cfg.conf_threshold,
                                    max_missing_share=cfg.max_missing_share, causal=causal)
        filled.valid[inp.detections.damaged] = False  # decoded only in part (docs/keypoints.md, "Damaged ...")
        gaps = ~inp.detections.detected  # (N,) frames that break the windows: no person
    else:
        filled = fill_missing(inp.xy, inp.conf, threshold=cfg.conf_threshold, max_missing_share=cfg.max_missing_share,
                              causal=causal)
        gaps = filled.missing.all(axis=1)  # (N,) frames that break the windows: no joint of the person
        if causal:  # or a joint not seen so far: it holds nothing (its input, 0 px), kept out of later windows
            gaps |= ~np.logical_or.accumulate(~filled.missing, axis=0).all(axis=1)
    n = len(inp.xy)
    if (~filled.valid).any():
        log.warning("%d of %d frames have no person, too many missing joints or damaged data: predicted but "
                    "flagged valid=False",
                    (~filled.valid).sum(), n)
    dev = torch.device(cfg.device)
    framing = frame_people(filled.xy, inp, cfg, causal)
    x = torch.as_tensor(framing.to_model(filled.xy), device=dev)  # (N, 17, 2)
    frames = model_frames(module.predictor, x, gaps, causal)  # (N, 17, 2), or windows (N, RF, 17, 2)
    windows = model_frames(module.refiner, x, gaps, causal) if window_of(module.refiner) > 1 else None  # (N, T, 17, 2)
    camera = torch.as_tensor(camera_vectors(inp, cfg, framing), device=dev)  # (N, 9)
    w = ~filled.missing
    w[~w.any(axis=1)] = True  # no joint of its own: the root follows the filled (interpolated or held) keypoints
    weights = torch.as_tensor(w, dtype=torch.float32, device=dev)
    seconds = {"detector": inp.detections.detect_seconds if inp.detections else math.nan, "lifter": 0.0, "refiner": 0.0}
    log.info("lifting %d frames: the predictor reads %s%s", n, describe(module.predictor, causal),
             f", the refiner {describe(module.refiner, causal)}" if windows is not None else "")
    with torch.no_grad():
        res = lift(module, frames, x, camera, weights, sampler, cfg, seconds, windows)
    hyps = res["hyps"]
    spread = (hyps - hyps.mean(1, keepdim=True)).norm(dim=-1).mean(1)  # (N, 17)
    mm = lambda t: (t.detach().cpu().double() * 1000.0).numpy().astype(np.float32)  # noqa: E731
    out = {
        "pose_3d": mm(res["refined"]), "initial": mm(res["initial"]), "hypotheses": mm(hyps), "spread": mm(spread),
        "root": mm(res["root"]), "valid": filled.valid, "missing": filled.missing,
        "joint_names": np.array(JOINT_NAMES), "frame_ids": np.array(inp.frame_ids),
        "reduction": np.array(cfg.reduction if module.refiner is not None else "initial"),
        "keypoints_2d": inp.xy.astype(np.float32), "scores": inp.conf.astype(np.float32),
        "image_size": inp.sizes.astype(np.int64), "fps": np.float64(inp.fps),
        "input_kind": np.array(inp.detections.kind if inp.detections is not None else "keypoints"),
        "crop_origin": framing.origin.astype(np.float32), "crop_size": framing.size.astype(np.float32),
    }
    if hyps.shape[1] >= 2:  # the checkpoint's calibration for this K applied to the spread (docs/uncertainty.md)
        sigma, radius90 = joint_uncertainty(hyps, res["flip_gap"], module.calibration, sampler.refine_kwargs())
        out["uncertainty"], out["uncertainty_radius90"] = mm(sigma), mm(radius90)
    if inp.detections is not None:
        det = inp.detections
        out |= {"detected": det.detected, "damaged": det.damaged, "landmarks_33": det.landmarks.astype(np.float32),
                "scores_33": det.visibility.astype(np.float32)}
    if smoother is not None:
        out["pose_3d_smoothed"] = smooth_runs(out["pose_3d"], out["valid"], smoother).astype(np.float32)
        log.info("smoothed pose_3d with the stored %s %s at %.1f frames/s", smoother["method"], smoother["params"],
                 smoother["fps"])
    return out, seconds


def report(out: dict[str, np.ndarray], seconds: dict[str, float]) -> str:
    """One line: the detection share and the frames/s of each stage."""
    n = len(out["pose_3d"])
    rate = lambda s: f"{n / s:.1f} frames/s" if s > 0 else "n/a"  # noqa: E731
    parts = []
    if "detected" in out:
        k = int(out["detected"].sum())
        parts.append(f"person found in {k} of {n} frames ({k / n:.1%}); detector {rate(seconds['detector'])}")
    refiner = "none (a predictor checkpoint)" if str(out["reduction"]) == "initial" else rate(seconds["refiner"])
    parts.append(f"lifter {rate(seconds['lifter'])}; refiner {refiner}")
    return "; ".join(parts)


def write_outputs(out: dict[str, np.ndarray], cfg: DictConfig, run_dir: Path) -> Path:
    path = Path(cfg.output)
    path = path if path.is_absolute() else run_dir / path
    atomic_write_npz(path, out)  # plain arrays: loads without pickle
    from drpose.vis import poses as vis

    valid = np.flatnonzero(out["valid"])
    if cfg.figure and len(valid):
        i = int(valid[len(valid) // 2])
        vis.plot_poses_3d(initial=out["initial"][i] / 1000, refined=out["pose_3d"][i] / 1000,
                          hypotheses=out["hypotheses"][i] / 1000, title=f"frame {out['frame_ids'][i]}",
                          path=path.with_suffix(".png"))
        if "uncertainty" in out:
            from drpose.vis.uncertainty import plot_pose_uncertainty

            plot_pose_uncertainty(out["pose_3d"][i], out["uncertainty"][i], path.with_name(f"{path.stem}_uncertainty.png"),
                                  title=f"frame {out['frame_ids'][i]}: calibrated uncertainty")
    if cfg.animate:
        fps = float(out["fps"]) if np.isfinite(out["fps"]) else cfg.fps
        vis.animate_poses(out["pose_3d"] / 1000, path.with_suffix(".gif"), fps=fps)
    if cfg.bvh:  # the animation (docs/animation.md)
        from drpose.animation.export import prediction_to_bvh

        log.info("animation: %s", prediction_to_bvh(path, fps=None if np.isfinite(out["fps"]) else float(cfg.fps)))
    if cfg.overlay and "detected" in out:
        from drpose.inference.overlays import write_overlay

        made = write_overlay(out, cfg, path)
        log.info("overlay: %s", made)
    return path


@reports_override_errors("predict")  # an override Hydra cannot apply: one error line
@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="predict")
@reports_user_errors
def main(cfg: DictConfig) -> Any:
    out, seconds = predict(cfg)
    path = write_outputs(out, cfg, Path(cfg.paths.output_dir))
    log.info("wrote %s (%d frames, %d hypotheses)", path, len(out["pose_3d"]), out["hypotheses"].shape[1])
    log.info(report(out, seconds))
    return str(path)


if __name__ == "__main__":
    main()
