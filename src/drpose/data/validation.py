"""Shared checks for pose files given by the user: every message names the file, the key and what was wrong.

All content problems raise :class:`PoseDataError` (a ``ValueError``); a missing file raises
``FileNotFoundError``. ``where`` arguments are human-readable locations such as
``"data_3d_h36m.npz: positions_3d['S1']['Walking']"``.
"""

from __future__ import annotations

import numbers
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import MISSING, fields
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from drpose.errors import UserError


class PoseDataError(UserError):
    """A pose file or a data option does not hold what drpose expects."""


def require_file(path: str | Path, what: str) -> Path:
    """``path`` as a Path if it is an existing file, else ``FileNotFoundError`` naming ``what``."""
    path = Path(path)
    if not path.is_file():
        hint = " (it is a directory)" if path.is_dir() else ""
        raise FileNotFoundError(f"{what} not found: {path}{hint}")
    return path


def load_npz(
    path: str | Path, keys: Sequence[str], what: str, optional: Sequence[str] = ()
) -> dict[str, Any]:
    """Read entries of a user-given ``.npz``; pickled dicts (VideoPose3D layout) are unwrapped.

    Every key in ``keys`` must be present; keys in ``optional`` are returned when present.
    ``allow_pickle=True`` is needed by the VideoPose3D layout: only call this on paths the user gave.
    """
    path = require_file(path, what)
    # Checked first so that np.load never falls back to unpickling a bare file.
    # np.load unpickles any file that does not start with the zip magic, whatever its end says.
    with open(path, "rb") as f:
        magic = f.read(4)
    if magic != b"PK\x03\x04" or not zipfile.is_zipfile(path):
        raise PoseDataError(f"{what} {path} is not a valid .npz archive (not a zip file)")
    try:
        archive = np.load(path, allow_pickle=True)
    except Exception as err:  # noqa: BLE001 - a damaged zip directory raises zipfile, OS and value errors
        raise PoseDataError(f"{what} {path} is not a valid .npz archive: {err}") from err
    with archive:
        missing = [k for k in keys if k not in archive.files]
        if missing:
            raise PoseDataError(f"{what} {path} has no key '{missing[0]}' (found: {sorted(archive.files)})")
        try:
            values = {k: archive[k] for k in (*keys, *optional) if k in archive.files}
        except Exception as err:  # noqa: BLE001 - a damaged member or pickle raises any type (zip, zlib, pickle)
            raise PoseDataError(f"{what} {path}: an entry cannot be read, the file is damaged "
                                f"({type(err).__name__}: {err})") from err
    return {k: v.item() if v.dtype == object and v.shape == () else v for k, v in values.items()}


def require_mapping(value: Any, where: str, expected: str) -> Mapping:
    """``value`` if it is a dict-like, else an error saying what ``where`` should hold."""
    if not isinstance(value, Mapping):
        raise PoseDataError(f"{where}: expected {expected}, found {type(value).__name__}")
    return value


def require_keys(mapping: Mapping, keys: Iterable[str], where: str) -> None:
    """Every key in ``keys`` is present in ``mapping``."""
    missing = [k for k in keys if k not in mapping]
    if missing:
        raise PoseDataError(f"{where}: missing key(s) {missing} (found: {sorted(map(str, mapping))})")


def require_known(names: Iterable[str], available: Iterable[str], what: str, where: str) -> None:
    """Every requested name is available; the error lists the available ones."""
    available = list(available)
    unknown = [n for n in names if n not in available]
    if unknown:
        plural = "s" if len(unknown) > 1 else ""
        raise PoseDataError(
            f"unknown {what}{plural} {unknown} in {where}; available: {sorted(map(str, available))}"
        )


def check_pose_array(
    value: Any, where: str, joints: Sequence[int], coords: int, frames: np.ndarray | None = None
) -> np.ndarray:
    """A finite float array of shape (frames, J, coords) with J in ``joints``.

    ``frames`` gives the file's frame number of each row when ``value`` is a selection of frames.
    """
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as err:  # ragged nested sequences
        raise PoseDataError(f"{where}: expected a numeric array of shape (frames, joints, {coords}), "
                            f"found a ragged sequence ({err})") from None
    if arr.dtype == object or not np.issubdtype(arr.dtype, np.number):
        raise PoseDataError(f"{where}: expected a numeric array, found dtype {arr.dtype}")
    allowed = " or ".join(str(j) for j in joints)
    if arr.ndim != 3 or arr.shape[1] not in joints or arr.shape[2] != coords:
        raise PoseDataError(
            f"{where}: expected shape (frames, {allowed}, {coords}), found {tuple(arr.shape)}"
        )
    check_finite(arr, where, frames)
    return arr


def check_finite(arr: np.ndarray, where: str, frames: np.ndarray | None = None) -> None:
    """No NaN or inf; the error gives the count and the first bad frame (leading axis, or ``frames``)."""
    bad = ~np.isfinite(arr)
    if bad.any():
        first = int(np.argwhere(bad)[0][0])
        first = first if frames is None else int(frames[first])
        raise PoseDataError(
            f"{where}: {int(bad.sum())} non-finite values (NaN/inf), first at frame {first}"
        )


T = TypeVar("T")


def _kind_error(default: Any, value: Any) -> str | None:
    """What ``value`` should have been, going by the field's default (None when it fits or the default is None)."""
    if isinstance(default, bool):
        return None if isinstance(value, (bool, np.bool_)) else "true or false"
    if isinstance(default, numbers.Integral):
        return None if isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_)) else "an integer"
    if isinstance(default, numbers.Real):
        return None if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)) else "a number"
    if isinstance(default, str):
        return None if isinstance(value, str) else "a string"
    if isinstance(default, tuple):
        if not isinstance(value, tuple):
            return "a list"
        inner = [_kind_error(default[0], v) for v in value] if default else []
        return next((f"a list of {e}s" if e != "a number" else "a list of numbers" for e in inner if e), None)
    return None


def config_from_mapping(cls: type[T], values: Mapping[str, Any] | None, where: str) -> T:
    """A config dataclass from a (Hydra) mapping; missing keys keep their defaults, lists become tuples; a value
    of another kind than its default (a string for a number, a number for a switch) is refused by name."""
    values = dict(values or {})
    known = [f.name for f in fields(cls)]
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise PoseDataError(f"{where}: unknown key(s) {unknown}; expected some of {known}")
    as_tuples = {
        k: tuple(v) if isinstance(v, Sequence) and not isinstance(v, str) else v for k, v in values.items()
    }
    defaults = {f.name: f.default for f in fields(cls) if f.default is not MISSING}
    for key, value in as_tuples.items():
        expected = _kind_error(defaults.get(key), value)
        if expected:
            raise PoseDataError(f"{where}.{key}: expected {expected}, found {value!r}")
    try:
        return cls(**as_tuples)
    except ValueError as err:
        raise PoseDataError(f"{where}: {err}") from err
