"""Atomic writes for prepared files: write a temporary file in the target folder, then ``os.replace``.

A reader never sees a half-written ``.npz`` or ``.json``: either the old file or the complete new one.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np


def _atomic_write(path: str | Path, write: Callable[[IO[bytes]], None]) -> Path:
    """Call ``write(file)`` on a temporary file beside ``path`` and move it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        if os.path.exists(tmp_name):
            os.unlink(tmp_name)
        raise
    return path


def save_npz(path: str | Path, compressed: bool = True, **arrays: Any) -> Path:
    """``np.savez[_compressed]`` to ``path`` atomically. Dicts are stored as pickled 0-d object arrays."""
    saver = np.savez_compressed if compressed else np.savez
    return _atomic_write(path, lambda handle: saver(handle, **arrays))


def save_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically."""
    text = json.dumps(obj, indent=2, sort_keys=False) + "\n"
    return _atomic_write(path, lambda handle: handle.write(text.encode("utf-8")))
