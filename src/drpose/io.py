"""File IO used everywhere: atomic writes (bytes, text, JSON, npz, any writer), SHA-256 digests, CSV tables.

An atomic write goes to a temporary file beside the target, is flushed to disk, then renamed into place
(``os.replace``): a reader sees the old file or the complete new one, never half of one. Written files get
mode 0644 (``mkstemp`` creates 0600).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from types import ModuleType
from typing import IO, Any

import numpy as np


def atomic_write_path(path: str | Path, write: Callable[[Path], Any]) -> Path:
    """Call ``write(tmp)`` with the path of a temporary file beside ``path`` (same suffix, so writers that
    pick a format from the name, like matplotlib, still can), then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], Any]) -> Path:
    """Call ``write(fileobj)`` on a temporary binary file beside ``path``, fsync it, rename it into place."""
    def to_file(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())

    return atomic_write_path(path, to_file)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    return atomic_write(path, lambda fh: fh.write(data))


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, obj: Any, indent: int | None = 2) -> Path:
    """``obj`` as JSON (indented, with a final newline) written atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=indent, sort_keys=False) + "\n")


def atomic_write_npz(path: str | Path, arrays: Mapping[str, Any], compressed: bool = False) -> Path:
    """``np.savez`` (or ``np.savez_compressed``) written atomically; dicts become pickled 0-d object arrays."""
    saver = np.savez_compressed if compressed else np.savez
    return atomic_write(path, lambda fh: saver(fh, **arrays))


def csv_text(rows: Sequence[Mapping[str, Any]]) -> str:
    """Rows as CSV text; the columns are every key in order of first appearance."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys)
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def write_csv(path: str | Path, rows: Sequence[Mapping[str, Any]]) -> Path | None:
    """Rows to a CSV file, atomically (:func:`csv_text`); nothing is written for no rows."""
    if not rows:
        return None
    return atomic_write_text(path, csv_text(rows))


def digest(*parts: Any) -> str:
    """Hex SHA-256 of JSON-serialisable parts (dataclasses allowed): the cache key of derived files."""
    def plain(x: Any) -> Any:
        if hasattr(x, "__dataclass_fields__"):
            return asdict(x)
        raise TypeError(f"cannot hash {type(x).__name__}")

    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=plain).encode()).hexdigest()


def file_digest(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def code_digest(*modules: ModuleType) -> str:
    """Hex SHA-256 of the source files of ``modules``: a code change regenerates the derived files."""
    return digest([file_digest(m.__file__) for m in modules])
