"""Calibration files: the JSON reader (``intrinsics`` list + ``extrinsics`` per subject) and the packaged
public Human3.6M calibration."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from drpose.geometry.cameras import Camera

ASSET_DIR = Path(__file__).with_name("assets")


def packaged_h36m_cameras() -> Path:
    """Path of the public Human3.6M calibration carried inside the package."""
    return ASSET_DIR / "h36m_cameras.json"


def load_cameras(path: str | Path, translation_scale: float = 1e-3) -> dict[str, list[Camera]]:
    """Read a calibration JSON (``intrinsics`` list + ``extrinsics`` per subject) into Cameras.

    ``translation_scale`` converts the file's camera centres to metres (the public files use mm).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"camera file not found: {path}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"camera file {path} is not valid JSON: {err}") from err
    for key in ("intrinsics", "extrinsics"):
        if key not in data:
            raise KeyError(f"camera file {path} has no key '{key}' (found: {sorted(data)})")
    intr = data["intrinsics"]
    cams: dict[str, list[Camera]] = {}
    for subject, extr in data["extrinsics"].items():
        if len(extr) != len(intr):
            raise ValueError(
                f"camera file {path}: subject {subject} has {len(extr)} extrinsics for {len(intr)} intrinsics"
            )
        cams[subject] = [
            Camera(
                id=str(i.get("id", k)),
                center=tuple(i["center"]),
                focal_length=tuple(i["focal_length"]),
                radial=tuple(i["radial_distortion"]),
                tangential=tuple(i["tangential_distortion"]),
                res_w=int(i["res_w"]),
                res_h=int(i["res_h"]),
                orientation=tuple(e["orientation"]),
                translation=tuple(np.asarray(e["translation"], dtype=np.float64) * translation_scale),
            )
            for k, (i, e) in enumerate(zip(intr, extr))
        ]
    return cams
