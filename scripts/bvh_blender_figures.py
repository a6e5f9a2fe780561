"""The measured figures of the Blender check (docs/animation.md) -> docs/bvh_blender_check.json.

    .venv/bin/python scripts/bvh_blender_figures.py --prediction outputs/.../prediction.npz \\
        --cmu CMU01 "Jump 01_01" --render docs/media/bvh_blender.png --render-frame 300

Each source is written as a BVH, imported by Blender (scripts/blender_check.py in .venv-blender) and compared
with drpose's forward kinematics of the file and with the input pose (drpose.animation.checks.compare). A CMU
clip's ground truth (world, z up, mm) is seen by an upright virtual camera looking along the world's +y, so
its prediction-like file has pose_3d = camera-frame joints - root, root = the hip, valid everywhere, 50 fps.
"""

from __future__ import annotations

import argparse
import json
import platform
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from drpose.animation.checks import check_prediction, passes

REPO = Path(__file__).resolve().parents[1]
CMU_3D = REPO.parent / "shared" / "data" / "cmu" / "data_3d_cmu.npz"


def cmu_prediction(subject: str, action: str, path: Path) -> Path:
    """A prediction-like .npz of a CMU clip's ground truth (module docstring)."""
    with np.load(CMU_3D, allow_pickle=True) as data:
        world = data["positions_3d"].item()[subject][action].astype(np.float64)  # (F, 17, 3) mm, z up
    camera = np.stack([world[..., 0], -world[..., 2], world[..., 1]], axis=-1)  # x right, y down, z forward
    np.savez(path, pose_3d=(camera - camera[:, :1]).astype(np.float32), root=camera[:, 0].astype(np.float32),
             valid=np.ones(len(camera), bool), fps=np.float64(50.0))
    return path


def cpu_model() -> str:
    out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    return next((line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name")),
                platform.processor())


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prediction", action="append", default=[], help="a prediction.npz of predict.py")
    parser.add_argument("--cmu", nargs=2, action="append", default=[], metavar=("SUBJECT", "ACTION"))
    parser.add_argument("--render", type=Path, default=None, help="render a frame of the last source to this PNG")
    parser.add_argument("--render-frame", type=int, default=0)
    parser.add_argument("--output", type=Path, default=REPO / "docs" / "bvh_blender_check.json")
    parser.add_argument("--note", default="", help="what the sources are (kept in the JSON)")
    parser.add_argument("--blender-python", type=Path, default=REPO / ".venv-blender" / "bin" / "python")
    args = parser.parse_args(argv)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        sources = [(Path(p).name if len(args.prediction) == 1 else p, Path(p)) for p in args.prediction]
        sources += [(f"CMU ground truth {s} '{a}'", cmu_prediction(s, a, Path(tmp) / f"{s}_{a.replace(' ', '_')}.npz"))
                    for s, a in args.cmu]
        for k, (label, path) in enumerate(sources):
            render = args.render if k == len(sources) - 1 else None
            figures = check_prediction(path, Path(tmp), args.blender_python, REPO / "scripts" / "blender_check.py",
                                       render=render, frame=args.render_frame)
            results[label] = figures | {"passes": passes(figures)}
            print(label, json.dumps(results[label]))
    bpy_version = subprocess.run([str(args.blender_python), "-c", "import bpy; print(bpy.app.version_string)"],
                                 capture_output=True, text=True).stdout.strip()
    shown = [a for k, a in enumerate(argv) if a != "--note" and (k == 0 or argv[k - 1] != "--note")]
    doc = {"command": "scripts/bvh_blender_figures.py " + shlex.join(shown), "blender": bpy_version,
           "cpu": cpu_model(), "note": args.note, "acceptance": "client_vs_fk_max_mm <= 1; client_vs_prediction_max_mm <= "
           "rescaled_vs_prediction_max_mm + 1; bone_direction_max_deg <= 0.5", "results": results}
    args.output.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main(sys.argv[1:])
