"""predict.py's path on the CMU benchmark's test clips, scored as eval.py scores them (issue 24 item 5).

    python scripts/predict_on_cmu.py <refiner.ckpt> [--framing person] [--eval results.json] [--out file.json]

Every test clip of every camera (detected 2D, all frames in order: 13,824 poses) goes through
``drpose.cli.predict.predict`` as a user's keypoint file would (pixels, the image size and the camera's focal
length and centre in the file; predict.py's defaults apart from ``sampler.H=1 reduction=average``, which is
what eval.py's ``p_agg`` of H=1 is). The 3D truth comes from the raw files (world mm through the camera's
extrinsics), not from the datamodule. Prints the frame-wise MPJPE (root-relative, mm) of the predictor and of
the refined pose, the share of frames the framing cropped, and, with ``--eval``, eval.py's frame-wise figures
of the same checkpoint (``initial/mpjpe_framewise``, ``p_agg/mpjpe_framewise`` of its results.json).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from drpose.cli.predict import predict
from drpose.geometry.cameras import world_to_camera
from drpose.locations import conf_dir
from drpose.metrics.functional import mpjpe
from drpose.protocols import CMU_TEST_SUBJECTS

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO.parent / "shared" / "data" / "cmu"  # ../shared, as the other scripts


def clips(data: Path):
    """(subject, action, camera index, 2D pixels (F, 17, 2), 3D camera frame mm (F, 17, 3), intrinsics)."""
    d2 = np.load(data / "data_2d_cmu_detector.npz", allow_pickle=True)["positions_2d"].item()
    d3 = np.load(data / "data_3d_cmu.npz", allow_pickle=True)["positions_3d"].item()
    cams = json.loads((data / "cameras.json").read_text())
    for subject in CMU_TEST_SUBJECTS:
        for action in sorted(d3[subject]):
            for c, (intr, extr) in enumerate(zip(cams["intrinsics"], cams["extrinsics"][subject])):
                xyz = world_to_camera(d3[subject][action].astype(np.float64), np.asarray(extr["orientation"]),
                                      np.asarray(extr["translation"]))  # (F, 17, 3) mm
                yield subject, action, c, d2[subject][action][c], xyz, intr


def mpjpe_per_frame(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(F,) root-relative MPJPE (drpose.metrics.functional.mpjpe, eval.py's), mm."""
    rel = lambda p: torch.as_tensor(p - p[:, :1])  # noqa: E731
    return mpjpe(rel(pred), rel(truth)).numpy()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument("ckpt", type=Path)
    p.add_argument("--framing", default=None, help="predict.py's framing (default: predict.yaml's)")
    p.add_argument("--data", type=Path, default=DEFAULT_DATA)
    p.add_argument("--eval", type=Path, default=None, help="eval.py's results.json of the same checkpoint")
    p.add_argument("--out", type=Path, default=None, help="write the figures as JSON here")
    args = p.parse_args()
    overrides = [f"ckpt_path={args.ckpt.resolve()}", "sampler.H=1", "reduction=average", "progress=false",
                 "figure=false", "overlay=false"] + ([f"framing={args.framing}"] if args.framing else [])
    initial, refined, cropped, per_clip = [], [], [], []
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"), tempfile.TemporaryDirectory() as tmp:
        for subject, action, c, xy, truth, intr in clips(args.data):
            f = Path(tmp) / "clip.npz"
            np.savez(f, keypoints=xy, width=intr["res_w"], height=intr["res_h"], layout="h36m17",
                     focal_length=intr["focal_length"], center=intr["center"])
            out, _ = predict(compose(config_name="predict", overrides=overrides + [f"input={f}"]))
            initial.append(mpjpe_per_frame(out["initial"].astype(np.float64), truth))
            refined.append(mpjpe_per_frame(out["pose_3d"].astype(np.float64), truth))
            cropped.append(out["crop_size"][:, 0] < intr["res_w"])
            per_clip.append({"subject": subject, "action": action, "camera": c, "frames": len(xy),
                             "initial": float(initial[-1].mean()), "refined": float(refined[-1].mean()),
                             "cropped_share": float(cropped[-1].mean())})
    result = {"checkpoint": str(args.ckpt), "framing": args.framing or "predict.yaml default",
              "frames": int(sum(len(x) for x in initial)),
              "initial/mpjpe_framewise": float(np.concatenate(initial).mean()),
              "refined/mpjpe_framewise": float(np.concatenate(refined).mean()),
              "cropped_share": float(np.concatenate(cropped).mean()), "clips": per_clip}
    print(f"predict.py ({result['framing']}), {result['frames']} test poses, frame-wise MPJPE: initial "
          f"{result['initial/mpjpe_framewise']:.2f} -> refined {result['refined/mpjpe_framewise']:.2f} mm; "
          f"{100 * result['cropped_share']:.1f} % of the frames cropped")
    if args.eval is not None:
        ev = json.loads(args.eval.read_text())
        result["eval"] = {k: ev[k] for k in ("initial/mpjpe_framewise", "p_agg/mpjpe_framewise")}
        print(f"eval.py ({args.eval}): initial {ev['initial/mpjpe_framewise']:.2f} -> refined "
              f"{ev['p_agg/mpjpe_framewise']:.2f} mm; predict.py - eval.py: initial "
              f"{result['initial/mpjpe_framewise'] - ev['initial/mpjpe_framewise']:+.2f}, refined "
              f"{result['refined/mpjpe_framewise'] - ev['p_agg/mpjpe_framewise']:+.2f} mm")
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
