"""Axis and unit conventions of source files: length units, and y-up -> z-up (right-handed) rotation."""

from __future__ import annotations

import numpy as np

# Millimetres per unit of a source file's lengths.
LENGTH_UNITS_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4, "inch": 25.4}
# The up axis a source may use; everything drpose writes is z up.
UP_AXES = ("z", "y")
AXES_NOTE = "right-handed, z up; y-up sources rotated +90 deg about x: (x, y, z) -> (x, -z, y)"


def metres_per_unit(unit: str) -> float:
    """Metres per ``unit`` (a key of :data:`LENGTH_UNITS_MM`)."""
    return LENGTH_UNITS_MM[unit] / 1000.0


def y_up_to_z_up(x: np.ndarray) -> np.ndarray:
    """(x, y, z) -> (x, -z, y): +90 degrees about x, so the source's y (up) becomes z (CMU README)."""
    return np.stack([x[..., 0], -x[..., 2], x[..., 1]], axis=-1)
