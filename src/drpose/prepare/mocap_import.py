"""``drpose-prepare mocap``: BVH or ASF/AMC motion capture -> ``data_3d_<name>.npz`` (Human3.6M-17, mm, z up).

Pipeline per clip: parse (:mod:`drpose.prepare.bvh`, :mod:`drpose.prepare.asf_amc`) -> per-node local
rotations and translations -> resample to the target rate -> forward kinematics -> the 17 joints from
the mapping in the config (``conf/mocap/*.yaml``; each joint the mean of named skeleton points) ->
millimetres -> z up -> ``positions_3d`` {subject: {action: float32 (F, 17, 3)}} + ``metadata`` (JSON).

Resampling interpolates *rotations*, not positions: output frame k is at time k / fps; between the two
source frames around it every node's local rotation is slerped and translations are interpolated
linearly, then the skeleton is posed, so bones keep their lengths exactly.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from drpose.errors import UserError
from drpose.geometry.axes import AXES_NOTE, LENGTH_UNITS_MM, y_up_to_z_up
from drpose.geometry.skeleton import JOINT_NAMES, PARENTS
from drpose.io import atomic_write_npz, file_digest
from drpose.locations import conf_dir
from drpose.prepare.asf_amc import read_amc, read_asf
from drpose.prepare.bvh import read_bvh

FORMATS = ("asf_amc", "bvh")
RESAMPLING_NOTE = "slerp of local joint rotations, linear root translation, then forward kinematics"


class Kinematic(Protocol):
    """What :mod:`bvh` and :mod:`asf_amc` motions provide."""

    point_names: list[str]
    path: Path

    def __len__(self) -> int: ...  # source frames

    def local_rotations(self) -> np.ndarray: ...  # (F, nodes, 3, 3)

    def local_translations(self) -> np.ndarray: ...  # (F, nodes, 3)

    def positions(self, rotations: np.ndarray, translations: np.ndarray) -> np.ndarray: ...  # (F, P, 3)


@dataclass(frozen=True)
class MocapConfig:
    """A joint mapping: for each Human3.6M joint, the source points averaged to make it."""

    path: Path
    format: str
    joints: tuple[tuple[str, ...], ...]  # 17 entries, Human3.6M order
    up_axis: str  # "y" or "z"
    source_fps: float | None  # AMC rate (AMC files carry none)
    unit_mm: float | None  # BVH length unit (BVH files carry none)


def load_config(path: str | Path) -> MocapConfig:
    """Read and validate a mapping YAML (keys: format, up_axis, joints, and source_fps or unit_mm)."""
    from omegaconf import OmegaConf

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mocap config not found: {path}")
    try:
        raw = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    except Exception as err:  # yaml and omegaconf raise their own error types
        raise ValueError(f"{path}: not a readable YAML config ({type(err).__name__}: {err})") from err
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: expected a mapping at the top level")
    fmt = raw.get("format")
    if fmt not in FORMATS:
        raise ValueError(f"{path}: key 'format' must be one of {FORMATS}, found {fmt!r}")
    up = raw.get("up_axis")
    if up not in ("y", "z"):
        raise ValueError(f"{path}: key 'up_axis' must be 'y' or 'z', found {up!r}")
    joints = raw.get("joints")
    if not isinstance(joints, dict):
        raise ValueError(f"{path}: key 'joints' must map the 17 Human3.6M joint names to point lists")
    missing = [j for j in JOINT_NAMES if j not in joints]
    extra = [j for j in joints if j not in JOINT_NAMES]
    if missing or extra:
        raise ValueError(f"{path}: 'joints' must name exactly the Human3.6M joints {list(JOINT_NAMES)}; "
                         f"missing {missing}, unknown {extra}")
    points = []
    for name in JOINT_NAMES:
        value = joints[name]
        value = [value] if isinstance(value, str) else value
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise ValueError(f"{path}: joints.{name} must be a point name or a non-empty list of them, "
                             f"found {joints[name]!r}")
        points.append(tuple(value))
    source_fps = raw.get("source_fps")
    unit_mm = raw.get("unit_mm")
    for key, val in (("source_fps", source_fps), ("unit_mm", unit_mm)):
        if val is not None and (not isinstance(val, (int, float)) or val <= 0):
            raise ValueError(f"{path}: key '{key}' must be a positive number, found {val!r}")
    return MocapConfig(path, fmt, tuple(points), up,
                       None if source_fps is None else float(source_fps), None if unit_mm is None else float(unit_mm))


def default_config_path(fmt: str) -> Path:
    """The CMU mapping shipped in the repository's ``conf/mocap`` folder."""
    name = {"asf_amc": "cmu_asf.yaml", "bvh": "cmu_bvh.yaml"}[fmt]
    return conf_dir() / "mocap" / name


def slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions (..., 4) with weights w (...,) in [0, 1]."""
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where(dot[..., None] < 0, -q1, q1)  # the shorter arc: q and -q are the same rotation
    dot = np.clip(np.abs(dot), -1.0, 1.0)
    theta = np.arccos(dot)
    sin = np.sin(theta)
    small = sin < 1e-8
    safe = np.where(small, 1.0, sin)
    a = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / safe)
    b = np.where(small, w, np.sin(w * theta) / safe)
    out = a[..., None] * q0 + b[..., None] * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def resample(
    rotations: np.ndarray, translations: np.ndarray, source_fps: float, target_fps: float
) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations (F, N, 3, 3) and translations (F, N, 3) at ``source_fps`` -> frames at k / target_fps
    for every k with k / target_fps within the clip (slerp / linear between the neighbouring frames)."""
    frames = rotations.shape[0]
    duration = (frames - 1) / source_fps
    count = int(np.floor(duration * target_fps + 1e-9)) + 1
    position = np.arange(count) / target_fps * source_fps  # fractional source frame of each output frame
    i0 = np.minimum(np.floor(position + 1e-9).astype(int), frames - 1)
    i1 = np.minimum(i0 + 1, frames - 1)
    w = np.clip(position - i0, 0.0, 1.0)  # (K,)
    quat = Rotation.from_matrix(rotations.reshape(-1, 3, 3)).as_quat().reshape(frames, -1, 4)  # (F, N, 4)
    weights = np.broadcast_to(w[:, None], (count, rotations.shape[1]))
    q = slerp(quat[i0], quat[i1], weights)  # (K, N, 4)
    rot = Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(count, -1, 3, 3)
    trans = translations[i0] * (1.0 - w)[:, None, None] + translations[i1] * w[:, None, None]
    return rot, trans


def map_joints(points: np.ndarray, point_names: list[str], config: MocapConfig) -> np.ndarray:
    """Skeleton points (F, P, 3) -> Human3.6M joints (F, 17, 3), each the mean of its mapped points."""
    index = {n: i for i, n in enumerate(point_names)}
    out = []
    for joint, names in zip(JOINT_NAMES, config.joints):
        unknown = [n for n in names if n not in index]
        if unknown:
            raise ValueError(f"{config.path}: joints.{joint} uses {unknown}, not points of this skeleton "
                             f"(available: {point_names})")
        out.append(points[:, [index[n] for n in names]].mean(axis=1))
    return np.stack(out, axis=1)  # (F, 17, 3)


def to_h36m(motion: Kinematic, config: MocapConfig, mm_per_unit: float, source_fps: float,
            target_fps: float | None) -> np.ndarray:
    """One parsed clip -> float32 (F, 17, 3) millimetres, z up, at ``target_fps`` (None: source rate)."""
    rotations, translations = motion.local_rotations(), motion.local_translations()
    if target_fps is not None:
        rotations, translations = resample(rotations, translations, source_fps, target_fps)
    joints = map_joints(motion.positions(rotations, translations), motion.point_names, config) * mm_per_unit
    if config.up_axis == "y":
        joints = y_up_to_z_up(joints)
    if not np.isfinite(joints).all():
        raise ValueError(f"{motion.path}: non-finite joint positions (nan or inf values in the file)")
    return joints.astype(np.float32)


def parse_units(text: str) -> float:
    """``--units``: a unit name (mm, cm, m, in) or a number of millimetres per file unit."""
    if text in LENGTH_UNITS_MM:
        return LENGTH_UNITS_MM[text]
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected one of {sorted(LENGTH_UNITS_MM)} or mm per unit, "
                                         f"found '{text}'") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"mm per unit must be positive, found {value}")
    return value


def import_files(args: argparse.Namespace) -> tuple[str, dict[str, np.ndarray], dict[str, dict]]:
    """Parse and convert the files named on the command line: (subject, {action: joints}, {action: info})."""
    files = [Path(f) for f in args.files]
    suffixes = {f.suffix.lower() for f in files}
    if suffixes == {".bvh"}:
        fmt, skeleton_file, motion_files = "bvh", None, files
    elif ".asf" in suffixes and suffixes <= {".asf", ".amc"}:
        asf = [f for f in files if f.suffix.lower() == ".asf"]
        if len(asf) != 1 or len(files) < 2:
            raise ValueError(f"ASF/AMC import needs one .asf and at least one .amc file, got {args.files}")
        fmt, skeleton_file, motion_files = "asf_amc", asf[0], [f for f in files if f != asf[0]]
    else:
        raise ValueError(f"expected .bvh files, or one .asf plus .amc files; got {args.files}")
    for f in files:
        if not f.is_file():
            raise FileNotFoundError(f"mocap file not found: {f}")
    config = load_config(args.config or default_config_path(fmt))
    if config.format != fmt:
        raise ValueError(f"{config.path}: format '{config.format}' does not match the {fmt} input files")
    actions = args.action or [f.stem for f in motion_files]
    if len(actions) != len(motion_files):
        raise ValueError(f"{len(actions)} --action names for {len(motion_files)} motion files")
    target_fps = args.fps if args.fps and args.fps > 0 else None  # None: keep the source rate
    skeleton = read_asf(skeleton_file) if skeleton_file else None
    if skeleton is not None and args.units is not None:
        raise ValueError(f"{skeleton_file} defines its length unit (:units length); --units is for BVH files")
    subject = args.subject or (skeleton_file or motion_files[0]).stem
    clips, info = {}, {}
    for action, path in zip(actions, motion_files):
        if skeleton is not None:
            motion: Kinematic = read_amc(path, skeleton)
            source_fps = args.source_fps or config.source_fps
            mm_per_unit = skeleton.mm_per_unit
            sources = [skeleton_file, path]
            if source_fps is None:
                raise ValueError(f"{config.path}: no 'source_fps' for AMC files; give --source-fps")
        else:
            motion = read_bvh(path)
            source_fps = args.source_fps or motion.fps
            mm_per_unit = args.units or config.unit_mm
            sources = [path]
            if mm_per_unit is None:
                raise ValueError(f"{config.path}: no 'unit_mm' for BVH files; give --units")
        if action in clips:
            raise ValueError(f"action name '{action}' given twice")
        clips[action] = to_h36m(motion, config, mm_per_unit, source_fps, target_fps)
        info[action] = {
            "format": fmt, "source_fps": source_fps, "source_frames": len(motion),
            "frames": int(len(clips[action])), "mm_per_source_unit": mm_per_unit, "config": config.path.name,
            "sources": [{"file": s.name, "sha256": file_digest(s)} for s in sources],
        }
    return subject, clips, info


def _merge_into(output: Path, subject: str, clips: dict, info: dict, fps: float | None) -> tuple[dict, dict]:
    """``--append``: the clips of an existing importer output plus the new ones (same rate required)."""
    with np.load(output, allow_pickle=True) as old:  # a file the user named
        if "positions_3d" not in old.files or "metadata" not in old.files:
            raise ValueError(f"{output}: --append needs a file written by drpose-prepare mocap (keys "
                             f"positions_3d, metadata), found keys {old.files}")
        positions = old["positions_3d"].item()
        metadata = json.loads(str(old["metadata"]))
    if metadata.get("fps") != fps:
        raise ValueError(f"{output}: holds clips at fps {metadata.get('fps')}, this import is at fps {fps}")
    positions.setdefault(subject, {}).update(clips)
    clip_info = metadata.get("clips", {})
    clip_info.setdefault(subject, {}).update(info)
    return positions, clip_info


def run(args: argparse.Namespace) -> int:
    """Entry point of ``drpose-prepare mocap``."""
    fps = args.fps if args.fps and args.fps > 0 else None
    output = Path(args.output)
    try:
        subject, clips, info = import_files(args)
        positions, clip_info = {subject: clips}, {subject: info}
        if args.append and output.is_file():
            positions, clip_info = _merge_into(output, subject, clips, info, fps)
    except ValueError as err:  # parse errors (BvhError, AsfAmcError): one error line (drpose.cli.user_errors)
        raise UserError(str(err)) from err
    metadata = {
        "joints": list(JOINT_NAMES), "parents": list(PARENTS), "units": "mm", "up_axis": "z",
        "axes": AXES_NOTE, "fps": fps, "resampling": RESAMPLING_NOTE if fps else "none (source rate kept)",
        "clips": clip_info,
    }
    path = atomic_write_npz(output, {"positions_3d": positions, "metadata": json.dumps(metadata)}, compressed=True)
    summary = ", ".join(f"{a} {len(c)} frames" for a, c in clips.items())
    print(f"wrote {path}: subject {subject}: {summary}")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``drpose-prepare mocap``."""
    p = subparsers.add_parser("mocap", help="BVH or ASF/AMC motion capture -> data_3d_<name>.npz",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+", help=".bvh files, or one .asf followed by its .amc files")
    p.add_argument("--output", required=True, help="output file, e.g. data_3d_mine.npz")
    p.add_argument("--config", help="joint mapping YAML (default: conf/mocap/cmu_asf.yaml or cmu_bvh.yaml)")
    p.add_argument("--fps", type=float, default=50.0, help="output frame rate; 0 keeps the source rate")
    p.add_argument("--source-fps", type=float, help="source rate (default: BVH Frame Time; config for AMC)")
    p.add_argument("--units", type=parse_units,
                   help="BVH length unit: mm, cm, m, in, or mm per unit (default: the config's unit_mm)")
    p.add_argument("--subject", help="subject name in the output (default: the .asf or first file's stem)")
    p.add_argument("--action", action="append",
                   help="action name per motion file, in order (repeat; default: file stems)")
    p.add_argument("--append", action="store_true", help="add the clips to an existing --output file")
    p.set_defaults(func=run)
