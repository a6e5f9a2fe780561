"""Calibration files: the JSON reader (``intrinsics`` list + ``extrinsics`` per subject) and the packaged
public Human3.6M calibration."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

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
        data = json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"camera file {path} is not valid JSON: {err}") from err
    if not isinstance(data, dict) or not isinstance(data.get("intrinsics"), list) or not isinstance(
            data.get("extrinsics"), dict):
        found = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise ValueError(f"camera file {path}: expected {{'intrinsics': [camera, ...], 'extrinsics': {{subject: "
                         f"[camera, ...]}}}}, found {found}")
    intr = data["intrinsics"]
    if not intr or not data["extrinsics"]:
        raise ValueError(f"camera file {path}: expected at least one camera in 'intrinsics' and one subject in "
                         f"'extrinsics', found {len(intr)} and {len(data['extrinsics'])}")
    cams: dict[str, list[Camera]] = {}
    for subject, extr in data["extrinsics"].items():
        if not isinstance(extr, list) or len(extr) != len(intr):
            found = f"{len(extr)} extrinsics" if isinstance(extr, list) else type(extr).__name__
            raise ValueError(f"camera file {path}: subject {subject} has {found} for {len(intr)} intrinsics")
        cams[subject] = [_camera(path, subject, k, i, e, translation_scale) for k, (i, e) in enumerate(zip(intr, extr))]
    return cams


# (key, number of values, rule) of every camera entry; "positive" values must be > 0.
_INTRINSICS = (("center", 2, "finite"), ("focal_length", 2, "positive"), ("radial_distortion", 3, "finite"),
               ("tangential_distortion", 2, "finite"))
_EXTRINSICS = (("orientation", 4, "unit"), ("translation", 3, "finite"))


def _values(path: Path, where: str, entry: Any, key: str, size: int, rule: str) -> tuple[float, ...]:
    """``size`` numbers under ``entry[key]``, checked against ``rule``, with a message naming the file."""
    value = entry.get(key) if isinstance(entry, dict) else None
    ok = isinstance(value, list) and len(value) == size and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    if ok:
        arr = np.asarray(value, dtype=np.float64)
        ok = bool(np.all(np.isfinite(arr))) and (rule != "positive" or bool(np.all(arr > 0)))
        ok = ok and (rule != "unit" or abs(np.linalg.norm(arr) - 1.0) < 1e-3)
    if not ok:
        expected = {"finite": "finite numbers", "positive": "positive numbers",
                    "unit": "numbers forming a unit quaternion (w, x, y, z)"}[rule]
        raise ValueError(f"camera file {path}: {where} '{key}' must be {size} {expected}, found {value!r:.80}")
    return tuple(float(v) for v in value)


def _camera(path: Path, subject: str, k: int, i: Any, e: Any, translation_scale: float) -> Camera:
    where = f"intrinsics[{k}]"
    intr = {key: _values(path, where, i, key, n, rule) for key, n, rule in _INTRINSICS}
    size = {}
    for key in ("res_w", "res_h"):
        v = i.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise ValueError(f"camera file {path}: {where} '{key}' must be a positive integer, found {v!r:.40}")
        size[key] = v
    extr = {key: _values(path, f"extrinsics[{subject!r}][{k}]", e, key, n, rule) for key, n, rule in _EXTRINSICS}
    cam = Camera(
        id=str(i.get("id", k)), center=intr["center"], focal_length=intr["focal_length"],
        radial=intr["radial_distortion"], tangential=intr["tangential_distortion"],
        res_w=size["res_w"], res_h=size["res_h"], orientation=extr["orientation"],
        translation=tuple(float(v) * translation_scale for v in extr["translation"]),
    )
    with np.errstate(over="ignore"):
        finite = np.all(np.isfinite(cam.intrinsic_vector())) and np.all(np.isfinite(cam.translation))
    if not finite:
        raise ValueError(f"camera file {path}: {where}: the normalised camera vector or the scaled translation "
                         f"overflows (values near the float limit)")
    return cam
