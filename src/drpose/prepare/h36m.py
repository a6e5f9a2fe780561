"""``drpose-prepare h36m``: the original Human3.6M release (CDF) to the VideoPose3D files
(docs/method.md#human36m-data).

Reads ``<source>/<subject>/MyPoseFeatures/D3_Positions/<Action>.cdf`` (variable ``Pose``, shape
(1, N, 96), millimetres, 32 joints) and writes ``data_3d_h36m.npz`` with ``positions_3d`` =
{subject: {action: float32 (N, 32, 3) metres}}, the way VideoPose3D's ``prepare_data_h36m.py`` does:
action names from the file names with "TakingPhoto" -> "Photo" and "WalkingDog" -> "WalkDog", "_ALL"
files skipped, S11 "Directions" (corrupt video in the release) skipped unless asked to keep it.
``--gt-2d`` also writes ``data_2d_h36m_gt.npz``: the 17 kept joints projected into the 4 cameras, pixels.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from drpose.errors import USER_ERROR_EXIT
from drpose.geometry.calibration import load_cameras, packaged_h36m_cameras
from drpose.geometry.cameras import Camera
from drpose.geometry.projection import metadata_2d, project_to_pixels
from drpose.geometry.skeleton import H36M32_KEPT
from drpose.io import atomic_write_npz

SUBJECTS = ("S1", "S5", "S6", "S7", "S8", "S9", "S11")
# VideoPose3D's renames, for one naming across subjects.
ACTION_RENAMES = (("TakingPhoto", "Photo"), ("WalkingDog", "WalkDog"))
POSE_FOLDER = Path("MyPoseFeatures") / "D3_Positions"
FILES_PER_SUBJECT = 30  # 15 actions x 2 trials in the original release


def canonical_action_name(file_stem: str) -> str:
    """Action name used in the npz files, from a CDF file name without its extension."""
    name = file_stem
    for old, new in ACTION_RENAMES:
        name = name.replace(old, new)
    return name


def read_pose_cdf(path: str | Path) -> np.ndarray:
    """One ``D3_Positions`` CDF file -> float32 (N, 32, 3) in metres."""
    import cdflib

    path = Path(path)
    try:
        cdf = cdflib.CDF(str(path))
        info = cdf.cdf_info()
    except Exception as err:  # cdflib raises several types for damaged files
        raise ValueError(f"{path}: not a readable CDF file ({type(err).__name__}: {err})") from err
    names = list(info.zVariables) + list(info.rVariables)
    if "Pose" not in names:
        raise ValueError(f"{path}: no variable 'Pose' (found: {names})")
    try:
        pose = np.asarray(cdf.varget("Pose"))
    except Exception as err:  # noqa: BLE001 - damaged records raise zlib, gzip, struct, memory errors
        raise ValueError(f"{path}: variable 'Pose' cannot be read ({type(err).__name__}: {err})") from err
    if pose.dtype.kind not in "biuf" or pose.ndim < 2 or pose.shape[-1] != 96 or pose.size == 0:
        raise ValueError(f"{path}: variable 'Pose' has shape {pose.shape}, expected (1, N, 96) (32 joints x 3, "
                         f"mm) of numbers, found {pose.dtype}")
    if not np.all(np.isfinite(pose)):
        raise ValueError(f"{path}: variable 'Pose' holds {int((~np.isfinite(pose)).sum())} NaN/inf values")
    with np.errstate(over="ignore"):
        positions = (pose.reshape(-1, 32, 3) / 1000.0).astype(np.float32)  # (N, 32, 3) mm -> metres
    if not np.all(np.isfinite(positions)):
        raise ValueError(f"{path}: variable 'Pose' holds values beyond the float32 range")
    return positions


def convert_3d(
    source: str | Path, subjects: tuple[str, ...] = SUBJECTS, keep_s11_directions: bool = False
) -> dict[str, dict[str, np.ndarray]]:
    """All CDF files of ``subjects`` -> {subject: {action: (N, 32, 3) metres}}."""
    source = Path(source)
    if not source.is_dir():
        raise FileNotFoundError(f"Human3.6M source folder not found: {source}")
    output: dict[str, dict[str, np.ndarray]] = {}
    for subject in subjects:
        folder = source / subject / POSE_FOLDER
        if not folder.is_dir():
            raise FileNotFoundError(
                f"{source}: no folder {subject}/{POSE_FOLDER.as_posix()} (expected the extracted original "
                "release: <subject>/MyPoseFeatures/D3_Positions/<Action>.cdf)"
            )
        files = sorted(p for p in folder.glob("*.cdf") if not p.stem.startswith("_ALL"))
        if not files:
            raise FileNotFoundError(f"{folder}: no .cdf files")
        if len(files) != FILES_PER_SUBJECT:
            print(f"warning: {subject}: {len(files)} CDF files, the full release has {FILES_PER_SUBJECT}",
                  file=sys.stderr)
        output[subject] = {}
        origin: dict[str, Path] = {}
        for path in files:
            if subject == "S11" and path.stem == "Directions" and not keep_s11_directions:
                continue  # corrupt video in the original release (VideoPose3D discards it too)
            action = canonical_action_name(path.stem)
            if action in origin:
                raise ValueError(f"{path} and {origin[action]} both give action name '{action}'")
            origin[action] = path
            output[subject][action] = read_pose_cdf(path)
    return output


def project_gt_2d(
    positions_3d: dict[str, dict[str, np.ndarray]], cameras: dict[str, list[Camera]]
) -> dict[str, dict[str, list[np.ndarray]]]:
    """Project the 17 kept joints into every camera of the subject: {subject: {action: [cams x (N, 17, 2)]}}."""
    output: dict[str, dict[str, list[np.ndarray]]] = {}
    for subject, actions in positions_3d.items():
        if subject not in cameras:
            raise KeyError(f"camera file has no extrinsics for subject {subject} (found: {sorted(cameras)})")
        output[subject] = {}
        for action, positions in actions.items():
            world = positions[:, list(H36M32_KEPT)].astype(np.float64)  # (N, 17, 3) metres
            output[subject][action] = list(project_to_pixels(world, cameras[subject]))  # cams x (N, 17, 2)
    return output


def run(args: argparse.Namespace) -> int:
    """Entry point of ``drpose-prepare h36m``."""
    try:
        positions = convert_3d(args.source, tuple(args.subjects), args.keep_s11_directions)
        output = Path(args.output)
        path_3d = atomic_write_npz(output / "data_3d_h36m.npz", {"positions_3d": positions}, compressed=True)
        counts = ", ".join(f"{s} {len(a)}" for s, a in positions.items())
        print(f"wrote {path_3d} (actions per subject: {counts})")
        policy = "kept" if args.keep_s11_directions else "skipped (corrupt video, as VideoPose3D)"
        print(f"S11 Directions: {policy}")
        if args.gt_2d:
            cameras = load_cameras(args.cameras)
            path_2d = atomic_write_npz(
                output / "data_2d_h36m_gt.npz",
                {"positions_2d": project_gt_2d(positions, cameras), "metadata": metadata_2d()},
                compressed=True,
            )
            print(f"wrote {path_2d} (cameras: {args.cameras})")
    except (FileNotFoundError, KeyError, ValueError) as err:
        print(f"error: {err.args[0] if isinstance(err, KeyError) else err}", file=sys.stderr)
        return USER_ERROR_EXIT
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``drpose-prepare h36m``."""
    p = subparsers.add_parser("h36m", help="Human3.6M original release (CDF) -> data_3d_h36m.npz",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--source", required=True, help="extracted Human3.6M folder holding S1, S5, ... S11")
    p.add_argument("--output", required=True, help="folder for data_3d_h36m.npz (and data_2d_h36m_gt.npz)")
    p.add_argument("--subjects", nargs="+", default=list(SUBJECTS), help="subjects to convert")
    p.add_argument("--keep-s11-directions", action="store_true",
                   help="keep S11 Directions (VideoPose3D discards it: corrupt video in the release)")
    p.add_argument("--gt-2d", action="store_true", help="also write data_2d_h36m_gt.npz by projection")
    p.add_argument("--cameras", default=str(packaged_h36m_cameras()),
                   help="calibration JSON for --gt-2d (default: the packaged public calibration)")
    p.set_defaults(func=run)
