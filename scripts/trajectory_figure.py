"""One joint's trajectory over a stretch of a CMU test clip, through predict.py, against the motion capture
(issue 25 item 8): a figure a user can look at instead of a table.

    python scripts/trajectory_figure.py --run "refined, noise per frame=<ckpt>" \
        --run "refined, noise per sequence=<ckpt>:sampler.noise=sequence" --run "smoothed=<ckpt>:smooth=val" \
        [--run "temporal=<temporal ckpt>"] --out docs/figures/trajectory.png

Each ``--run LABEL=CKPT[:override ...]`` runs ``drpose.cli.predict.predict`` on the clip's detected 2D (the
benchmark's camera in the keypoint file, ``sampler.H=1 reduction=average``, predict.py's other defaults, the
overrides after ``:`` separated by spaces); ``smooth=val`` plots its ``pose_3d_smoothed``. The first run's
initial (predictor) pose is plotted too. Top three panels: the joint's x, y, z (camera frame, root-relative, mm);
bottom: each frame's MPJPE (root-relative, all joints, mm). Beside the PNG, ``<out>.json`` holds every series and,
per run, the stretch's MPJPE, MPJVE (mm/frame) and acceleration error (mm/frame^2), as drpose.metrics computes them.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from drpose.cli.predict import predict
from drpose.geometry.skeleton import JOINT_NAMES
from drpose.locations import conf_dir
from drpose.metrics.temporal import acceleration_error, velocity_error

sys.path.insert(0, str(Path(__file__).resolve().parent))
from predict_on_cmu import DEFAULT_DATA, clips, mpjpe_per_frame  # noqa: E402  (the same clips, the same score)


def parse_run(text: str) -> tuple[str, Path, list[str]]:
    """``LABEL=CKPT[:override override ...]`` -> (label, checkpoint, overrides)."""
    label, sep, rest = text.partition("=")
    if not sep or not label or not rest:
        raise SystemExit(f"error: --run {text!r}: expected LABEL=CKPT[:override ...]")
    ckpt, _, extra = rest.partition(":")
    if not Path(ckpt).is_file():
        raise SystemExit(f"error: --run {label}: no checkpoint file {ckpt}")
    return label, Path(ckpt).resolve(), extra.split()


def scores(pred: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """MPJPE, MPJVE and acceleration error (root-relative, mm) of one stretch (F, 17, 3)."""
    rel = lambda p: torch.as_tensor(p - p[:, :1])  # noqa: E731
    return {"mpjpe": float(mpjpe_per_frame(pred, truth).mean()),
            "mpjve": float(velocity_error(rel(pred), rel(truth)).mean()),
            "accel_error": float(acceleration_error(rel(pred), rel(truth)).mean())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument("--run", action="append", required=True, help="LABEL=CKPT[:override ...] (repeatable)")
    p.add_argument("--subject", default=None, help="a CMU test subject (default: the first)")
    p.add_argument("--action", default=None, help="its clip (default: the first by name)")
    p.add_argument("--camera", type=int, default=0)
    p.add_argument("--start", type=int, default=0)
    p.add_argument("--frames", type=int, default=200)
    p.add_argument("--joint", default="RWrist", choices=JOINT_NAMES)
    p.add_argument("--data", type=Path, default=DEFAULT_DATA)
    p.add_argument("--out", type=Path, required=True, help="the PNG (its numbers go to the same name .json)")
    args = p.parse_args()
    runs = [parse_run(r) for r in args.run]
    found = next((c for c in clips(args.data) if (args.subject in (None, c[0])) and (args.action in (None, c[1]))
                  and c[2] == args.camera), None)
    if found is None:
        raise SystemExit(f"error: no test clip subject={args.subject} action={args.action} camera={args.camera}")
    subject, action, camera, xy, truth, intr = found
    stretch = slice(args.start, args.start + args.frames)
    if args.start < 0 or args.start + args.frames > len(xy) or args.frames < 3:
        raise SystemExit(f"error: frames {args.start}-{args.start + args.frames} of a {len(xy)}-frame clip")
    j = JOINT_NAMES.index(args.joint)
    series = {"ground truth": truth}
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"), tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "clip.npz"  # the whole clip, so that windows and smoothers see its frames
        np.savez(f, keypoints=xy, width=intr["res_w"], height=intr["res_h"], layout="h36m17",
                 focal_length=intr["focal_length"], center=intr["center"])
        for i, (label, ckpt, extra) in enumerate(runs):
            overrides = [f"ckpt_path={ckpt}", f"input={f}", "sampler.H=1", "reduction=average", "progress=false",
                         "figure=false", "overlay=false", *extra]
            out, _ = predict(compose(config_name="predict", overrides=overrides))
            if i == 0:
                series["initial (predictor)"] = out["initial"].astype(np.float64)
            key = "pose_3d_smoothed" if "smooth=val" in extra else "pose_3d"
            series[label] = out[key].astype(np.float64)
    rel = {k: (v - v[:, :1])[stretch] for k, v in series.items()}  # (F, 17, 3) root-relative, mm
    report = {"subject": subject, "action": action, "camera": camera, "frames": [args.start, args.start + args.frames],
              "joint": args.joint, "runs": {label: str(ckpt) + (" " + " ".join(extra) if extra else "")
                                            for label, ckpt, extra in runs},
              "scores": {k: scores(v, rel["ground truth"]) for k, v in rel.items() if k != "ground truth"},
              "series": {k: v[:, j].round(2).tolist() for k, v in rel.items()}}
    plot(rel, j, report, args.out)
    args.out.with_suffix(".json").write_text(json.dumps(report, indent=1) + "\n")
    for k, s in report["scores"].items():
        print(f"{k}: MPJPE {s['mpjpe']:.1f} mm, MPJVE {s['mpjve']:.2f} mm/frame, accel {s['accel_error']:.2f} mm/frame^2")


def plot(rel: dict[str, np.ndarray], j: int, report: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    frames = np.arange(*report["frames"])
    for k, v in rel.items():
        style = {"color": "black", "lw": 2.0} if k == "ground truth" else {"lw": 1.0}
        for a in range(3):
            axes[a].plot(frames, v[:, j, a], label=k, **style)
        if k != "ground truth":
            s = report["scores"][k]
            axes[3].plot(frames, mpjpe_per_frame(v, rel["ground truth"]), lw=1.0,
                         label=f"{k}: {s['mpjpe']:.1f} mm, accel {s['accel_error']:.1f} mm/frame²")
    for a, name in enumerate("xyz"):
        axes[a].set_ylabel(f"{report['joint']} {name} (mm)")
    axes[3].set_ylabel("MPJPE (mm)")
    axes[3].set_xlabel("frame (50 fps)")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[3].legend(fontsize=8, loc="upper right")
    fig.suptitle(f"{report['subject']} {report['action']}, camera {report['camera']}: {report['joint']} relative "
                 "to the pelvis (camera frame), detected 2D")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
