"""Atomic writes for prepared files: write a temporary file in the target folder, then ``os.replace``.

A reader never sees a half-written ``.npz`` or ``.json``: either the old file or the complete new one.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np

from drpose.checkpoint import atomic_write_bytes


def _atomic_write(path: str | Path, write: Callable[[IO[bytes]], None]) -> Path:
    """Call ``write(file)`` on a temporary file beside ``path`` and move it into place."""
    atomic_write_bytes(path, write)
    return Path(path)


def save_npz(path: str | Path, compressed: bool = True, **arrays: Any) -> Path:
    """``np.savez[_compressed]`` to ``path`` atomically. Dicts are stored as pickled 0-d object arrays."""
    saver = np.savez_compressed if compressed else np.savez
    return _atomic_write(path, lambda handle: saver(handle, **arrays))


def save_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON to ``path`` atomically."""
    text = json.dumps(obj, indent=2, sort_keys=False) + "\n"
    return _atomic_write(path, lambda handle: handle.write(text.encode("utf-8")))
