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
import zlib
from pathlib import Path

import numpy as np

from drpose.errors import UserError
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


class CdfError(UserError):
    """A Human3.6M ``.cdf`` file that cannot be read; the message names the file and what was expected."""


# CDF data types of integers and floats -> bytes per value (CDF internal format description, section 2.6).
CDF_NUMBER_SIZES = {1: 1, 2: 2, 4: 4, 8: 8, 11: 1, 12: 2, 14: 4, 21: 4, 22: 8, 41: 1, 44: 4, 45: 8}
GZIP_MAX_RATIO = 1032  # deflate's largest expansion: a compressed block of n bytes holds at most 1032 n bytes
_VDR_MIN, _VXR_MIN = 8 + 336, 8 + 20  # smallest zVDR / VXR blocks (CDF 3 layout), bytes


def _u(data: bytes, at: int, width: int, signed: bool = True) -> int:
    return int.from_bytes(data[at:at + width], "big", signed=signed)


def _v3_image(raw: bytes) -> bytes | None:
    """The uncompressed CDF-3 bytes cdflib parses (a whole-file-compressed CDF inflated the way cdflib does,
    refused past deflate's largest expansion); ``None`` for a version-2 file (not pre-checked)."""
    if raw[:4].hex() != "cdf30001":
        if raw[:4].hex() in ("cdf26002", "0000ffff"):
            return None
        raise ValueError(f"magic number {raw[:4].hex()}, expected cdf30001 (CDF 3) or cdf26002 / 0000ffff (CDF 2)")
    if raw[4:8].hex() == "0000ffff":
        return raw
    size, cpr = _u(raw, 8, 8, signed=False), _u(raw, 20, 8)  # CCR: block size, CPR offset
    if not (32 <= size <= len(raw) - 8 and 0 <= cpr <= len(raw) - 32):
        raise ValueError("damaged compressed-file record (CCR)")
    kind, data = _u(raw, cpr + 12, 4), raw[40:8 + size]
    limit = GZIP_MAX_RATIO * len(raw)
    if kind == 5:  # gzip
        inflate = zlib.decompressobj(wbits=47)
        body = inflate.decompress(data, limit)
        if inflate.unconsumed_tail:
            raise ValueError(f"compressed data inflates past {limit:,} bytes")
    elif kind == 1:  # run-length encoding of zeros
        body, i = bytearray(), 0
        while i < len(data):
            body += b"\0" * (data[i + 1] + 1) if data[i] == 0 and i + 1 < len(data) else data[i:i + 1]
            i += 2 if data[i] == 0 else 1
    else:
        raise ValueError(f"compression type {kind}, expected gzip (5) or run-length (1)")
    return bytes.fromhex("cdf300010000ffff") + bytes(body)


def _check_v3_layout(image: bytes, variable: str) -> list[str]:
    """Bounds check of every count and offset cdflib loops over or allocates from before it reads
    ``variable`` (CDF-3 layout: CDR, GDR, the r/z VDR chains, the variable's VXR tree); a damaged
    count (a flipped byte in a dimension count made cdflib loop 2**28 times) raises ValueError. Returns the
    variable names (z then r)."""
    length = len(image)

    def block(at: int, minimum: int, what: str) -> int:
        size = _u(image, at, 8, signed=False) if 0 <= at <= length - 8 else -1
        if not minimum <= size <= length - at:
            raise ValueError(f"{what} at byte {at} declares {size} bytes, the file has {length}")
        return size

    cdr = block(8, 8 + 48, "descriptor record (CDR)")
    gdr = 8 + cdr
    gdr_size = block(gdr, 8 + 76, "global record (GDR)")
    heads = {"z": _u(image, gdr + 20, 8), "r": _u(image, gdr + 12, 8)}
    counts = {"z": _u(image, gdr + 60, 4), "r": _u(image, gdr + 44, 4)}
    r_dims = _u(image, gdr + 56, 4)
    if not 0 <= r_dims <= (gdr_size - 84) // 4:
        raise ValueError(f"global record declares {r_dims} rVariable dimensions, it has room for "
                         f"{max((gdr_size - 84) // 4, 0)}")
    names, target = [], None
    for kind in ("z", "r"):
        if not 0 <= counts[kind] <= length // _VDR_MIN:
            raise ValueError(f"global record declares {counts[kind]} {kind}Variables, the file has room for "
                             f"at most {length // _VDR_MIN}")
        at, seen = heads[kind], set()
        for _ in range(counts[kind]):
            if at in seen:
                raise ValueError(f"{kind}Variable records form a loop at byte {at}")
            seen.add(at)
            size = block(at, 8 + 332, f"{kind}Variable record (VDR)")
            if _u(image, at + 8, 4) == 8:  # cdflib reads a zVariable's own dimension count, whatever the chain
                dims = _u(image, at + 340, 4)
                if not 0 <= dims <= (size - _VDR_MIN) // 8:
                    raise ValueError(f"zVariable record at byte {at} declares {dims} dimensions, it has room "
                                     f"for {max((size - _VDR_MIN) // 8, 0)}")
            elif size < 8 + 332 + 4 * r_dims:
                raise ValueError(f"rVariable record at byte {at} has {size} bytes, too few for {r_dims} dimensions")
            name = image[at + 84:at + 340].decode("ascii", "replace").replace("\x00", "")
            names.append(name)
            if target is None and name.strip().lower() == variable.lower():
                target = at
            at = _u(image, at + 12, 8)
    if target is None:
        return names
    if _u(image, target + 48, 4) != 0:
        raise ValueError(f"variable '{variable}' declares sparse records, expected every record stored")
    stack, seen = [_u(image, target + 28, 8)], set()  # the VXR tree cdflib walks
    while stack:
        at = stack.pop()
        if at in seen or len(seen) > length // _VXR_MIN:
            raise ValueError(f"variable '{variable}': index records (VXR) form a loop at byte {at}, or are more "
                             "than the file can hold")
        seen.add(at)
        size = block(at, _VXR_MIN, f"variable '{variable}': index record (VXR)")
        entries, used = _u(image, at + 20, 4), _u(image, at + 24, 4)
        if not 0 <= used <= entries <= (size - _VXR_MIN) // 16:
            raise ValueError(f"variable '{variable}': index record at byte {at} declares {used} of {entries} "
                             f"entries, it has room for {(size - _VXR_MIN) // 16}")
        for i in range(used):
            child = _u(image, at + 28 + 8 * entries + 8 * i, 8)
            block(child, 12, f"variable '{variable}': data record")
            if _u(image, child + 8, 4) == 6:
                stack.append(child)
        if _u(image, at + 12, 8) != 0:
            stack.append(_u(image, at + 12, 8))
    return names


def _check_declared_size(cdf, path: Path, data_bytes: int, file_compressed: bool) -> None:
    """The records x record size ``Pose`` declares (cdflib's ``varinq``) fit in the file's ``data_bytes``
    (x 1032 if compressed): cdflib allocates and zero-fills the declared size before it reads a byte (a
    damaged record count once asked for 11 GB)."""
    info = cdf.varinq("Pose")
    if info.Data_Type not in CDF_NUMBER_SIZES:
        raise CdfError(f"{path}: variable 'Pose' has CDF data type {info.Data_Type_Description} "
                       f"({info.Data_Type}), expected integers or floats")
    shape = [info.Dim_Sizes[x] for x in range(info.Num_Dims) if info.Dim_Vary[x] != 0]  # as cdflib counts
    records = info.Last_Rec + 1 if info.Rec_Vary else 1
    if any(d < 0 for d in shape) or records < 0:
        raise CdfError(f"{path}: variable 'Pose' declares {records} records of shape {shape}, expected "
                       "(1, N, 96)")
    record_bytes = CDF_NUMBER_SIZES[info.Data_Type] * int(np.prod(shape, dtype=object))
    compressed = file_compressed or bool(info.Compress)
    capacity = data_bytes * (GZIP_MAX_RATIO if compressed else 1)
    if records * record_bytes > capacity:
        raise CdfError(f"{path}: variable 'Pose' declares {records:,} records of {record_bytes:,} bytes "
                       f"(shape {shape}, {info.Data_Type_Description}), {records * record_bytes:,} bytes in all, "
                       f"more than the file can hold ({capacity:,} bytes{', compressed' if compressed else ''}): "
                       "expected (1, N, 96) values stored in the file")


def read_pose_cdf(path: str | Path) -> np.ndarray:
    """One ``D3_Positions`` CDF file -> float32 (N, 32, 3) in metres; a damaged file raises :class:`CdfError`.

    Before cdflib parses a CDF-3 file, the counts and offsets it loops over or allocates from are checked
    against the file (``_check_v3_layout``), and before it reads ``Pose`` the declared records x record size
    against the bytes the file can hold (x 1032 for compressed data). Version-2 files get only the second
    check (cdflib still reads them; the layout check knows the CDF-3 layout only)."""
    import cdflib

    path = Path(path)
    try:
        raw = path.read_bytes()
        image = _v3_image(raw)
        names = _check_v3_layout(image, "Pose") if image is not None else None
        cdf = cdflib.CDF(str(path))
        if names is None:
            info = cdf.cdf_info()
            names = list(info.zVariables) + list(info.rVariables)
    except Exception as err:  # cdflib raises several types for damaged files
        raise CdfError(f"{path}: not a readable CDF file ({type(err).__name__}: {err})") from err
    if "Pose" not in names:
        raise CdfError(f"{path}: no variable 'Pose' (found: {names})")
    try:
        _check_declared_size(cdf, path, len(image if image is not None else raw),
                             image is None and raw[4:8].hex() != "0000ffff")
    except CdfError:
        raise
    except Exception as err:  # noqa: BLE001 - a damaged variable record raises struct, type, index errors
        raise CdfError(f"{path}: variable 'Pose' cannot be read ({type(err).__name__}: {err})") from err
    try:
        pose = np.asarray(cdf.varget("Pose"))
    except Exception as err:  # noqa: BLE001 - damaged records raise zlib, gzip, struct, memory errors
        raise CdfError(f"{path}: variable 'Pose' cannot be read ({type(err).__name__}: {err})") from err
    if pose.dtype.kind not in "biuf" or pose.ndim < 2 or pose.shape[-1] != 96 or pose.size == 0:
        raise CdfError(f"{path}: variable 'Pose' has shape {pose.shape}, expected (1, N, 96) (32 joints x 3, "
                       f"mm) of numbers, found {pose.dtype}")
    if not np.all(np.isfinite(pose)):
        raise CdfError(f"{path}: variable 'Pose' holds {int((~np.isfinite(pose)).sum())} NaN/inf values")
    with np.errstate(over="ignore"):
        positions = (pose.reshape(-1, 32, 3) / 1000.0).astype(np.float32)  # (N, 32, 3) mm -> metres
    if not np.all(np.isfinite(positions)):
        raise CdfError(f"{path}: variable 'Pose' holds values beyond the float32 range")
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
    except (KeyError, ValueError) as err:  # what the source files hold: one error line (drpose.cli.user_errors)
        raise UserError(err.args[0] if isinstance(err, KeyError) else str(err)) from err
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
