"""The comparisons of docs/animation.md: a client's joints against drpose's forward kinematics of the file,
and against the predicted pose (next to what rescaling each bone to its fixed length alone costs)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

from drpose.animation.export import animate, frame_rate, world_points, write_animation
from drpose.animation.hierarchy import H36M_BVH_NAMES
from drpose.animation.prediction_file import read_prediction
from drpose.geometry.skeleton import BONES
from drpose.prepare.bvh import read_bvh

MM_PER_CM = 10.0


def file_joints(path: str | Path) -> np.ndarray:
    """(F, 17, 3) the named joints of a written BVH by drpose's own forward kinematics (world frame, cm)."""
    motion = read_bvh(path)
    points = motion.positions(motion.local_rotations(), motion.local_translations())  # (F, nodes, 3)
    names = motion.point_names
    return points[:, [names.index(n) for n in H36M_BVH_NAMES]]


def blender_to_world(heads_m: np.ndarray) -> np.ndarray:
    """Blender's Z-up metres (imported with axis_forward=-Z, axis_up=Y, global_scale=0.01, which maps a BVH
    point (x, y, z) cm to (x, -z, y) / 100) back to the BVH world frame in cm."""
    return np.stack([heads_m[..., 0], heads_m[..., 2], -heads_m[..., 1]], axis=-1) * 100.0


def bone_angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(F, 16) the angle in degrees between the bones of two (F, 17, 3) poses."""
    child, parent = [c for c, _ in BONES], [p for _, p in BONES]
    u, v = a[:, child] - a[:, parent], b[:, child] - b[:, parent]
    cos = (u * v).sum(-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def compare(client: np.ndarray, fk: np.ndarray, predicted: np.ndarray, rescaled: np.ndarray,
            own: np.ndarray) -> dict[str, float]:
    """Figures in mm and degrees: ``client`` (the reader's joints), ``fk`` (drpose's FK of the file),
    ``predicted`` (the input pose) and ``rescaled`` (its bones at the file's lengths), all (F, 17, 3) cm;
    the predicted-pose figures over the ``own`` (F,) frames (not held)."""
    error = lambda x, y: np.linalg.norm(x - y, axis=-1) * MM_PER_CM  # noqa: E731  (F', 17) mm
    return {
        "frames": int(len(client)), "frames_compared_with_prediction": int(own.sum()),
        "client_vs_fk_max_mm": float(error(client, fk).max()),
        "client_vs_prediction_max_mm": float(error(client[own], predicted[own]).max()),
        "rescaled_vs_prediction_max_mm": float(error(rescaled[own], predicted[own]).max()),
        "client_vs_prediction_mean_mm": float(error(client[own], predicted[own]).mean()),
        "rescaled_vs_prediction_mean_mm": float(error(rescaled[own], predicted[own]).mean()),
        "bone_direction_max_deg": float(bone_angles_deg(client[own], predicted[own]).max()),
    }


def passes(figures: dict[str, float]) -> bool:
    """The acceptance of docs/animation.md: FK within 1 mm; no worse than the bone rescaling plus 1 mm;
    bone directions within 0.5 degrees."""
    return (figures["client_vs_fk_max_mm"] <= 1.0
            and figures["client_vs_prediction_max_mm"] <= figures["rescaled_vs_prediction_max_mm"] + 1.0
            and figures["bone_direction_max_deg"] <= 0.5)


def blender_joints(bvh: Path, python: Path, script: Path, render: Path | None = None, frame: int = 0) -> np.ndarray:
    """(F, 17, 3) the named joints as Blender's BVH importer poses them (``script`` = scripts/blender_check.py
    run by ``python`` of .venv-blender), back in the BVH world frame, cm; optionally a rendered frame."""
    heads = bvh.with_name(f"{bvh.stem}_blender.npz")
    command = [str(python), str(script), str(bvh), str(heads)]
    if render is not None:
        command += ["--render", str(render), "--frame", str(frame)]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{script} failed ({done.returncode}):\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
    with np.load(heads) as data:
        names = [str(n) for n in data["names"]]
        return blender_to_world(data["heads"][:, [names.index(n) for n in H36M_BVH_NAMES]])


def check_prediction(prediction: Path, workdir: Path, python: Path, script: Path, fps: float | None = None,
                     render: Path | None = None, frame: int = 0) -> dict[str, float]:
    """Write the prediction's BVH into ``workdir``, read it back with Blender and :func:`compare`."""
    seq = read_prediction(prediction)
    points = world_points(seq)
    anim = animate(points, seq.valid, str(prediction))
    bvh = write_animation(anim, workdir / f"{prediction.stem}.bvh", frame_rate(seq, fps, str(prediction)))
    client = blender_joints(bvh, python, script, render, frame)
    return compare(client, file_joints(bvh), points, anim.points, ~anim.held)
