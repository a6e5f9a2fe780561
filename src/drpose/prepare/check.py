"""``drpose-prepare check <folder>``: is a prepared data folder usable? (docs/method.md#human36m-data,
docs/method.md#mpi-inf-3dhp-data)

Checks the files of Human3.6M (``data_3d_h36m.npz`` + ``data_2d_h36m_<source>.npz``), MPI-INF-3DHP
(``data_test_3dhp.npz``, optional ``data_train_3dhp.npz``) or the CMU benchmark (``data_3d_cmu.npz``,
``data_2d_cmu_<source>.npz``, ``cameras.json``): files present, keys, subjects, shapes, joint counts,
finite values, units, and 2D/3D frame counts per subject/action/camera. Prints one line per finding;
the exit code is 0 only when nothing is missing or wrong (NOTE lines do not count).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drpose.geometry.calibration import load_cameras
from drpose.geometry.skeleton import LEFT, NUM_JOINTS, RIGHT
from drpose.prepare.h36m import SUBJECTS as H36M_SUBJECTS
from drpose.protocols import CMU_SUBJECTS, MPI3DHP_SEQUENCES

NUM_CAMERAS = 4
FILES_3D = {"h36m": "data_3d_h36m.npz", "3dhp": "data_test_3dhp.npz", "cmu": "data_3d_cmu.npz"}
LEVELS = ("OK", "NOTE", "MISSING", "ERROR")


@dataclass
class Report:
    """Findings of a check, in order; usable when there is no MISSING or ERROR line."""

    lines: list[tuple[str, str]] = field(default_factory=list)

    def add(self, level: str, message: str) -> None:
        assert level in LEVELS
        self.lines.append((level, message))

    @property
    def problems(self) -> list[str]:
        return [m for level, m in self.lines if level in ("MISSING", "ERROR")]

    @property
    def usable(self) -> bool:
        return not self.problems

    def render(self) -> str:
        return "\n".join(f"  {level:<8} {message}" for level, message in self.lines)


def _load(path: Path, keys: tuple[str, ...], report: Report) -> dict | None:
    """The listed keys of an npz file (0-d object arrays unwrapped), or None after reporting why not."""
    if not path.is_file():
        report.add("MISSING", f"{path.name}: file not found")
        return None
    try:
        with np.load(path, allow_pickle=True) as npz:  # files inside the folder the user named
            absent = [k for k in keys if k not in npz.files]
            if absent:
                report.add("ERROR", f"{path.name}: no key {', '.join(repr(k) for k in absent)} "
                                    f"(keys found: {npz.files})")
                return None
            return {k: npz[k].item() if npz[k].dtype == object and npz[k].shape == () else npz[k] for k in keys}
    except Exception as err:  # zip, pickle and format errors all mean "not a usable npz"
        report.add("ERROR", f"{path.name}: cannot be read as .npz ({type(err).__name__}: {err})")
        return None


def _shape_problem(array: object, tail: tuple[int, ...]) -> str | None:
    """Why ``array`` is not a finite float array of shape (N, *tail) with N > 0, or None."""
    if not isinstance(array, np.ndarray) or array.dtype.kind != "f":
        return f"expected a float array, found {type(array).__name__}" + (
            f" of {array.dtype}" if isinstance(array, np.ndarray) else "")
    if array.ndim != 1 + len(tail) or tuple(array.shape[1:]) != tail or len(array) == 0:
        return f"shape {array.shape}, expected (N, {', '.join(map(str, tail))}) with N > 0"
    if not np.isfinite(array).all():
        return f"{int((~np.isfinite(array)).sum())} non-finite values"
    return None


def check_positions_3d(path: Path, subjects: tuple[str, ...], joints: int, units: str,
                       report: Report) -> dict[str, dict[str, int]] | None:
    """``positions_3d`` {subject: {action: (N, joints, 3)}}; returns the frame counts of the good clips."""
    data = _load(path, ("positions_3d",), report)
    if data is None:
        return None
    positions = data["positions_3d"]
    if not isinstance(positions, dict):
        report.add("ERROR", f"{path.name}: 'positions_3d' is {type(positions).__name__}, expected a dict")
        return None
    missing = [s for s in subjects if s not in positions]
    if missing:
        report.add("MISSING", f"{path.name}: subjects {', '.join(missing)} (expected {', '.join(subjects)})")
    frames: dict[str, dict[str, int]] = {}
    bad, largest = 0, 0.0
    for subject, actions in positions.items():
        if not isinstance(actions, dict):
            report.add("ERROR", f"{path.name}: {subject} is {type(actions).__name__}, expected {{action: array}}")
            bad += 1
            continue
        frames[subject] = {}
        for action, array in actions.items():
            problem = _shape_problem(array, (joints, 3))
            if problem:
                report.add("ERROR", f"{path.name}: {subject}/{action}: {problem}")
                bad += 1
                continue
            frames[subject][action] = len(array)
            largest = max(largest, float(np.abs(array).max()))
    # Poses span a few metres: metres stay below ~50, millimetres reach hundreds or thousands.
    if units == "m" and largest > 50:
        report.add("ERROR", f"{path.name}: coordinates up to {largest:.0f}: looks like millimetres, expected metres")
    if units == "mm" and 0 < largest < 50:
        report.add("ERROR", f"{path.name}: coordinates only up to {largest:.2f}: looks like metres, expected mm")
    total = sum(sum(a.values()) for a in frames.values())
    counts = ", ".join(f"{s} {len(a)}" for s, a in frames.items())
    if not bad:
        report.add("OK", f"{path.name}: {len(frames)} subjects, {sum(len(a) for a in frames.values())} actions "
                         f"({counts}), {joints} joints, {total} frames, {units}")
    return frames


def check_positions_2d(path: Path, frames_3d: dict[str, dict[str, int]], max_frame_diff: int,
                       report: Report) -> None:
    """A VideoPose3D 2D file against the 3D frame counts: cameras, shapes, metadata, frame counts."""
    data = _load(path, ("positions_2d", "metadata"), report)
    if data is None:
        return
    positions, metadata = data["positions_2d"], data["metadata"]
    start = len(report.problems)
    if not isinstance(metadata, dict):
        report.add("ERROR", f"{path.name}: 'metadata' is {type(metadata).__name__}, expected a dict")
    else:
        if metadata.get("num_joints") != NUM_JOINTS:
            report.add("ERROR", f"{path.name}: metadata num_joints is {metadata.get('num_joints')!r}, "
                                f"expected {NUM_JOINTS}")
        symmetry = metadata.get("keypoints_symmetry")
        if symmetry is None or [list(s) for s in symmetry] != [list(LEFT), list(RIGHT)]:
            report.add("ERROR", f"{path.name}: metadata keypoints_symmetry is {symmetry!r}, "
                                f"expected {[list(LEFT), list(RIGHT)]}")
    if not isinstance(positions, dict):
        report.add("ERROR", f"{path.name}: 'positions_2d' is {type(positions).__name__}, expected a dict")
        return
    truncated = []
    for subject, actions in frames_3d.items():
        for action, n3d in actions.items():
            views = positions.get(subject, {}).get(action) if isinstance(positions.get(subject), dict) else None
            if views is None:
                report.add("MISSING", f"{path.name}: {subject}/{action} (present in the 3D file)")
                continue
            if not isinstance(views, (list, tuple)) or len(views) != NUM_CAMERAS:
                found = len(views) if isinstance(views, (list, tuple)) else type(views).__name__
                report.add("ERROR", f"{path.name}: {subject}/{action}: {found} cameras, expected a list of "
                                    f"{NUM_CAMERAS}")
                continue
            for cam, array in enumerate(views):
                problem = _shape_problem(array, (NUM_JOINTS, 2))
                if problem:
                    report.add("ERROR", f"{path.name}: {subject}/{action} camera {cam}: {problem}")
                elif len(array) != n3d and abs(len(array) - n3d) > max_frame_diff:
                    report.add("ERROR", f"{path.name}: {subject}/{action} camera {cam}: {len(array)} 2D frames "
                                        f"but {n3d} 3D frames (differ by more than {max_frame_diff})")
                elif len(array) != n3d:
                    truncated.append(f"{subject}/{action} camera {cam} ({len(array)} vs {n3d})")
    if truncated:
        report.add("NOTE", f"{path.name}: 2D and 3D frame counts differ by at most {max_frame_diff} in "
                           f"{len(truncated)} views, truncated to the shorter when loading: {', '.join(truncated)}")
    extra = [f"{s}/{a}" for s, acts in positions.items() if isinstance(acts, dict)
             for a in acts if a not in frames_3d.get(s, {})]
    if extra:
        report.add("NOTE", f"{path.name}: {len(extra)} clips without 3D are ignored: {', '.join(extra[:10])}")
    if len(report.problems) == start:
        report.add("OK", f"{path.name}: {NUM_CAMERAS} cameras x {sum(len(a) for a in frames_3d.values())} "
                         f"clips, {NUM_JOINTS} joints, frame counts agree with the 3D file")


def _check_2d_files(folder: Path, prefix: str, frames_3d: dict | None, max_frame_diff: int,
                    report: Report, examples: str) -> None:
    files = sorted(folder.glob(f"{prefix}*.npz"))
    if not files:
        report.add("MISSING", f"no 2D file {prefix}<source>.npz (e.g. {examples})")
    for path in files:
        if frames_3d is None:
            report.add("NOTE", f"{path.name}: not checked against the 3D file (the 3D file is not usable)")
        else:
            check_positions_2d(path, frames_3d, max_frame_diff, report)


def check_h36m(folder: Path, report: Report, max_frame_diff: int) -> None:
    """Human3.6M: 32-joint 3D in metres, 2D files for every 3D clip."""
    frames = check_positions_3d(folder / FILES_3D["h36m"], H36M_SUBJECTS, 32, "m", report)
    _check_2d_files(folder, "data_2d_h36m_", frames, max_frame_diff, report,
                    "data_2d_h36m_gt.npz, data_2d_h36m_cpn_ft_h36m_dbb.npz")


def check_cmu(folder: Path, report: Report, max_frame_diff: int) -> None:
    """CMU benchmark: 17-joint 3D in mm, 2D files, and cameras for every subject."""
    frames = check_positions_3d(folder / FILES_3D["cmu"], CMU_SUBJECTS, NUM_JOINTS, "mm", report)
    _check_2d_files(folder, "data_2d_cmu_", frames, max_frame_diff, report,
                    "data_2d_cmu_gt.npz, data_2d_cmu_detector.npz")
    camera_file = folder / "cameras.json"
    if not camera_file.is_file():
        report.add("MISSING", "cameras.json: file not found (intrinsics and per-subject extrinsics)")
        return
    try:
        cameras = load_cameras(camera_file)
    except (ValueError, KeyError, TypeError) as err:
        report.add("ERROR", f"cameras.json: {err.args[0] if isinstance(err, KeyError) else err}")
        return
    without = [s for s in (frames or {}) if s not in cameras]
    wrong = [f"{s} ({len(c)})" for s, c in cameras.items() if len(c) != NUM_CAMERAS]
    if without:
        report.add("MISSING", f"cameras.json: no extrinsics for subjects {', '.join(without)}")
    if wrong:
        report.add("ERROR", f"cameras.json: expected {NUM_CAMERAS} cameras per subject, found {', '.join(wrong)}")
    if not without and not wrong:
        report.add("OK", f"cameras.json: {NUM_CAMERAS} cameras for each of {len(cameras)} subjects")


def check_3dhp(folder: Path, report: Report, max_frame_diff: int) -> None:
    """MPI-INF-3DHP test file: {TS: {valid (N,), data_3d (N,17,3) mm, data_2d (N,17,2) px}}."""
    name = FILES_3D["3dhp"]
    data = _load(folder / name, ("data",), report)
    if data is not None:
        sequences = data["data"]
        if not isinstance(sequences, dict):
            report.add("ERROR", f"{name}: 'data' is {type(sequences).__name__}, expected {{TS: dict}}")
            sequences = {}
        missing = [ts for ts in MPI3DHP_SEQUENCES if ts not in sequences]
        if missing:
            report.add("MISSING", f"{name}: sequences {', '.join(missing)}")
        for ts, seq in sequences.items():
            start = len(report.problems)
            keys = [k for k in ("valid", "data_3d", "data_2d") if not isinstance(seq, dict) or k not in seq]
            if keys:
                report.add("ERROR", f"{name}: {ts}: no {', '.join(keys)}")
                continue
            valid = np.asarray(seq["valid"]).astype(bool).reshape(-1)
            lengths = {k: len(np.asarray(seq[k])) for k in ("valid", "data_3d", "data_2d")}
            if len(set(lengths.values())) != 1:
                report.add("ERROR", f"{name}: {ts}: frame counts differ: {lengths}")
                continue
            for key, tail in (("data_3d", (NUM_JOINTS, 3)), ("data_2d", (NUM_JOINTS, 2))):
                problem = _shape_problem(np.asarray(seq[key])[valid], tail)
                if problem:
                    report.add("ERROR", f"{name}: {ts} {key} (valid frames): {problem}")
            if not valid.any():
                report.add("ERROR", f"{name}: {ts}: no valid frames")
            elif len(report.problems) == start and np.abs(np.asarray(seq["data_3d"])[valid]).max() < 50:
                report.add("ERROR", f"{name}: {ts} data_3d: coordinates below 50: looks like metres, expected mm")
            if len(report.problems) == start:
                report.add("OK", f"{name}: {ts}: {int(valid.sum())} valid of {len(valid)} frames")
    train = folder / "data_train_3dhp.npz"
    if not train.is_file():
        report.add("NOTE", "data_train_3dhp.npz: absent (only needed to train on 3DHP; the paper's protocol "
                           "trains on Human3.6M)")
        return
    data = _load(train, ("data",), report)
    if data is None:
        return
    start = len(report.problems)
    for seq, entry in (data["data"].items() if isinstance(data["data"], dict) else []):
        cams = entry[0] if isinstance(entry, (list, tuple)) and entry and isinstance(entry[0], dict) else None
        if cams is None:
            report.add("ERROR", f"data_train_3dhp.npz: {seq}: expected [{{camera: {{data_3d, data_2d}}}}]")
            continue
        for cam, d in cams.items():
            p3 = _shape_problem(d.get("data_3d") if isinstance(d, dict) else None, (NUM_JOINTS, 3))
            p2 = _shape_problem(d.get("data_2d") if isinstance(d, dict) else None, (NUM_JOINTS, 2))
            if p3 or p2:
                report.add("ERROR", f"data_train_3dhp.npz: {seq} camera {cam}: {p3 or p2}")
            elif len(d["data_3d"]) != len(d["data_2d"]):
                report.add("ERROR", f"data_train_3dhp.npz: {seq} camera {cam}: {len(d['data_2d'])} 2D frames "
                                    f"but {len(d['data_3d'])} 3D frames")
    if not isinstance(data["data"], dict):
        report.add("ERROR", f"data_train_3dhp.npz: 'data' is {type(data['data']).__name__}, expected a dict")
    elif len(report.problems) == start:
        report.add("OK", f"data_train_3dhp.npz: {len(data['data'])} sequences")


CHECKS = {"h36m": check_h36m, "3dhp": check_3dhp, "cmu": check_cmu}


def check_folder(folder: str | Path, dataset: str | None = None, max_frame_diff: int = 10) -> dict[str, Report]:
    """Check ``folder`` for ``dataset`` (or every dataset whose 3D file is there): {dataset: Report}."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"folder not found: {folder}")
    datasets = [dataset] if dataset else [d for d, f in FILES_3D.items() if (folder / f).is_file()]
    if not datasets:
        raise FileNotFoundError(f"{folder}: cannot tell the dataset: none of {', '.join(FILES_3D.values())} "
                                "is there; pass --dataset to see what is missing")
    reports = {}
    for name in datasets:
        reports[name] = Report()
        CHECKS[name](folder, reports[name], max_frame_diff)
    return reports


def run(args: argparse.Namespace) -> int:
    """Entry point of ``drpose-prepare check``."""
    reports = check_folder(args.folder, args.dataset, args.max_frame_diff)  # a missing folder: one error line
    for name, report in reports.items():
        print(f"{args.folder} ({name}):")
        print(report.render())
        verdict = "usable" if report.usable else f"NOT usable ({len(report.problems)} problems)"
        print(f"{name}: {verdict}")
    return 0 if all(r.usable for r in reports.values()) else 1


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``drpose-prepare check``."""
    p = subparsers.add_parser("check", help="validate a prepared data folder", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folder", help="folder with the prepared files")
    p.add_argument("--dataset", choices=sorted(CHECKS), help="which dataset (default: by the files present)")
    p.add_argument("--max-frame-diff", type=int, default=10,
                   help="largest 2D/3D frame-count difference accepted (truncated when loading)")
    p.set_defaults(func=run)
