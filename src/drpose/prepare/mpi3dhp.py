"""``drpose-prepare 3dhp``: MPI-INF-3DHP test annotations (MATLAB v7.3) to ``data_test_3dhp.npz``
(docs/method.md#mpi-inf-3dhp-data).

The official ``mpi_inf_3dhp_test_set/TS<k>/annot_data.mat`` files are HDF5. MATLAB writes arrays
column-major, so h5py sees every MATLAB shape reversed: the MATLAB arrays ``annot2`` (2, 17, 1, N),
``annot3`` and ``univ_annot3`` (3, 17, 1, N) and ``valid_frame`` (1, N) read as (N, 1, 17, 2),
(N, 1, 17, 3) and (N, 1); in that order the values are already frame-major, joint, coordinate, so
dropping the singleton axis is all that is needed (no transpose).

Output: key ``data`` = {TS: {``valid`` bool (N,), ``data_3d`` float32 (N, 17, 3) mm, ``data_2d`` float32
(N, 17, 2) px}} with the joints in 3DHP's test order (head_top, neck, ..., pelvis 14, spine, head;
``drpose`` readers map them to Human3.6M order), plus ``metadata`` (JSON string: which 3D annotation
was used, units, joint order, image resolution per sequence).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from drpose.errors import UserError
from drpose.io import atomic_write_npz
from drpose.protocols import MPI3DHP_JOINTS, MPI3DHP_SEQUENCES

RESOLUTION = {"TS1": (2048, 2048), "TS2": (2048, 2048), "TS3": (2048, 2048), "TS4": (2048, 2048),
              "TS5": (1920, 1080), "TS6": (1920, 1080)}  # (width, height) px
ANNOTATIONS_3D = ("annot3", "univ_annot3")


def _read_dataset(mat, path: Path, key: str, tail: tuple[int, ...]) -> np.ndarray:
    """Dataset ``key`` as h5py shows it, (N, *tail); ``tail`` is the reversed MATLAB shape without N."""
    import h5py

    if key not in mat:
        # a damaged name table gives names h5py returns as bytes: show every name as text
        raise ValueError(f"{path}: no dataset '{key}' (found: {sorted(str(k) for k in mat.keys())})")
    if not isinstance(mat[key], h5py.Dataset) or mat[key].dtype.kind not in "biuf":
        found = mat[key].dtype if isinstance(mat[key], h5py.Dataset) else type(mat[key]).__name__
        raise ValueError(f"{path}: '{key}' is {found}, expected a numeric dataset")
    values = np.asarray(mat[key][()])
    if values.ndim != 1 + len(tail) or tuple(values.shape[1:]) != tail:
        matlab = tuple(reversed(tail)) + ("N",)
        raise ValueError(
            f"{path}: dataset '{key}' has shape {values.shape} as read by h5py, expected (N, "
            f"{', '.join(map(str, tail))}) (MATLAB size {matlab}, reversed by HDF5's row-major view)"
        )
    return values


def read_annotations(path: str | Path, annotation_3d: str = "annot3") -> dict[str, np.ndarray]:
    """One ``annot_data.mat`` -> {valid (N,) bool, data_3d (N, 17, 3) mm, data_2d (N, 17, 2) px}."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"annotation file not found: {path}")
    if annotation_3d not in ANNOTATIONS_3D:
        raise ValueError(f"annotation_3d must be one of {ANNOTATIONS_3D}, got '{annotation_3d}'")
    if not h5py.is_hdf5(path):
        raise ValueError(f"{path}: not an HDF5 file (the release's annot_data.mat is MATLAB v7.3 = HDF5)")
    try:
        with h5py.File(path, "r") as mat:
            valid = _read_dataset(mat, path, "valid_frame", (1,))[:, 0]  # (N,)
            pose_2d = _read_dataset(mat, path, "annot2", (1, 17, 2))[:, 0]  # (N, 17, 2)
            pose_3d = _read_dataset(mat, path, annotation_3d, (1, 17, 3))[:, 0]  # (N, 17, 3)
    except (OSError, RuntimeError, KeyError) as err:  # HDF5's errors for a damaged file or object
        raise ValueError(f"{path}: damaged HDF5 file ({type(err).__name__}: {err})") from err
    counts = {"valid_frame": len(valid), "annot2": len(pose_2d), annotation_3d: len(pose_3d)}
    if len(set(counts.values())) != 1:
        raise ValueError(f"{path}: frame counts differ between datasets: {counts}")
    if not np.isin(valid, (0, 1)).all():
        raise ValueError(f"{path}: 'valid_frame' holds values other than 0 and 1: {np.unique(valid)[:10]}")
    keep = valid.astype(bool)
    with np.errstate(over="ignore"):
        out = {"valid": keep, "data_3d": pose_3d.astype(np.float32), "data_2d": pose_2d.astype(np.float32)}
    for name, key in (("annot2", "data_2d"), (annotation_3d, "data_3d")):  # invalid frames may hold garbage
        bad = ~np.isfinite(out[key][keep]).all(axis=(1, 2))  # (valid frames,)
        if bad.any():
            raise ValueError(f"{path}: '{name}' holds NaN/inf (or values beyond float32) in valid frame "
                             f"{int(np.flatnonzero(keep)[np.argmax(bad)])}")
    return out


def convert_test_set(
    source: str | Path, sequences: tuple[str, ...] = MPI3DHP_SEQUENCES, annotation_3d: str = "annot3"
) -> dict[str, dict[str, np.ndarray]]:
    """Every ``<source>/TS*/annot_data.mat`` -> {TS: {valid, data_3d, data_2d}}."""
    source = Path(source)
    if not source.is_dir():
        raise FileNotFoundError(f"3DHP test-set folder not found: {source}")
    missing = [ts for ts in sequences if not (source / ts / "annot_data.mat").is_file()]
    if missing:
        raise FileNotFoundError(
            f"{source}: missing {', '.join(f'{ts}/annot_data.mat' for ts in missing)} "
            "(expected the extracted mpi_inf_3dhp_test_set folder)"
        )
    return {ts: read_annotations(source / ts / "annot_data.mat", annotation_3d) for ts in sequences}


def run(args: argparse.Namespace) -> int:
    """Entry point of ``drpose-prepare 3dhp``."""
    try:
        data = convert_test_set(args.source, tuple(args.sequences), args.annotation_3d)
    except (KeyError, ValueError) as err:  # what the annotation files hold: one error line (drpose.cli.user_errors)
        raise UserError(err.args[0] if isinstance(err, KeyError) else str(err)) from err
    metadata = {
        "data_3d_source": args.annotation_3d,
        "units": {"data_3d": "mm", "data_2d": "px"},
        "joints": list(MPI3DHP_JOINTS),
        "resolution": {ts: list(RESOLUTION[ts]) for ts in data if ts in RESOLUTION},
    }
    path = atomic_write_npz(Path(args.output) / "data_test_3dhp.npz", {"data": data, "metadata": json.dumps(metadata)},
                            compressed=True)
    summary = ", ".join(f"{ts} {int(d['valid'].sum())}/{len(d['valid'])} valid" for ts, d in data.items())
    print(f"wrote {path} (3D from {args.annotation_3d}; {summary})")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``drpose-prepare 3dhp``."""
    p = subparsers.add_parser("3dhp", help="MPI-INF-3DHP test set (annot_data.mat) -> data_test_3dhp.npz",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--source", required=True, help="the mpi_inf_3dhp_test_set folder (holding TS1..TS6)")
    p.add_argument("--output", required=True, help="folder for data_test_3dhp.npz")
    p.add_argument("--sequences", nargs="+", default=list(MPI3DHP_SEQUENCES), help="test sequences to convert")
    p.add_argument("--annotation-3d", choices=ANNOTATIONS_3D, default="annot3",
                   help="3D annotation for data_3d (annot3, as most public code; some files use univ_annot3)")
    p.set_defaults(func=run)
