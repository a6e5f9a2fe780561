"""Writing a BVH file of the :mod:`drpose.animation.hierarchy` skeleton (the format as
:mod:`drpose.prepare.bvh` reads it): the root has OFFSET 0 0 0 and the only position channels."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from drpose.animation.hierarchy import EULER_ORDER, JOINTS
from drpose.io import atomic_write_text

DECIMALS = 6
ROTATION_CHANNELS = " ".join(f"{axis}rotation" for axis in EULER_ORDER)


def _number(x: float) -> str:
    text = f"{x:.{DECIMALS}f}"
    return "0." + "0" * DECIMALS if text == "-0." + "0" * DECIMALS else text


def hierarchy_text(offsets: np.ndarray, end_sites: dict[int, np.ndarray]) -> str:
    """The HIERARCHY block: ``offsets`` (len(JOINTS), 3), ``end_sites`` joint index -> (3,) End Site OFFSET."""
    out = io.StringIO()

    def vector(v: np.ndarray) -> str:
        return " ".join(_number(float(c)) for c in v)

    def write(i: int, depth: int) -> None:
        tab = "\t" * depth
        joint = JOINTS[i]
        root = joint.parent < 0
        out.write(f"{tab}{'ROOT' if root else 'JOINT'} {joint.name}\n{tab}{{\n")
        out.write(f"{tab}\tOFFSET {vector(offsets[i])}\n")
        channels = f"6 Xposition Yposition Zposition {ROTATION_CHANNELS}" if root else f"3 {ROTATION_CHANNELS}"
        out.write(f"{tab}\tCHANNELS {channels}\n")
        for c, child in enumerate(JOINTS):
            if child.parent == i:
                write(c, depth + 1)
        if i in end_sites:
            out.write(f"{tab}\tEnd Site\n{tab}\t{{\n{tab}\t\tOFFSET {vector(end_sites[i])}\n{tab}\t}}\n")
        out.write(f"{tab}}}\n")

    out.write("HIERARCHY\n")
    write(0, 0)
    return out.getvalue()


def write_bvh(path: str | Path, offsets: np.ndarray, end_sites: dict[int, np.ndarray], root_position: np.ndarray,
              euler_degrees: np.ndarray, fps: float) -> Path:
    """Write the file atomically: ``root_position`` (F, 3), ``euler_degrees`` (F, len(JOINTS), 3) in the order
    of :data:`EULER_ORDER` (channel order), frame time 1 / ``fps``; every value with :data:`DECIMALS` decimals."""
    frames = len(root_position)
    if not (np.isfinite(root_position).all() and np.isfinite(euler_degrees).all() and np.isfinite(offsets).all()):
        raise ValueError("write_bvh: non-finite values (the caller must hold such frames)")
    values = np.concatenate([root_position, euler_degrees.reshape(frames, -1)], axis=1)  # (F, 3 + 3 J)
    body = io.StringIO()
    body.write(f"MOTION\nFrames: {frames}\nFrame Time: {1.0 / fps:.10f}\n")
    for row in values:
        body.write(" ".join(_number(float(v)) for v in row) + "\n")
    path = Path(path)
    atomic_write_text(path, hierarchy_text(offsets, end_sites) + body.getvalue())
    return path
