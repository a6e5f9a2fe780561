"""Where drpose finds its own files outside the package: the repository's ``conf/`` folder."""

from __future__ import annotations

from pathlib import Path


def conf_dir() -> Path:
    """The repository's ``conf/`` folder: the Hydra config of every entry point (present in a checkout or an
    editable install), and the mocap joint mappings (``conf/mocap``)."""
    return Path(__file__).resolve().parents[2] / "conf"
