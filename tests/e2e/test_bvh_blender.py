"""Blender's own BVH importer reads drpose's BVH as drpose means it (docs/animation.md): its joints within 1 mm
of drpose's forward kinematics of the file, and within 1 mm of what rescaling each bone to its fixed length
alone costs against the input pose, bone directions within 0.5 degrees. Needs ``make install-blender``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_animation_bvh import camera_mm, world_clip, write_prediction

from drpose.animation.checks import check_prediction

REPO = Path(__file__).resolve().parents[2]
BLENDER_PYTHON = REPO / ".venv-blender" / "bin" / "python"
SCRIPT = REPO / "scripts" / "blender_check.py"

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def blender() -> Path:
    if not BLENDER_PYTHON.is_file():
        reason = f"{BLENDER_PYTHON} is absent: run `make install-blender` (bpy==5.0.1, Python 3.11)"
        print(f"skipped: {reason}")
        pytest.skip(reason)
    return BLENDER_PYTHON


def test_blender_reads_the_bvh_as_written(tmp_path, blender):
    poses = camera_mm(world_clip(frames=50, seed=3))
    valid = np.ones(len(poses), bool)
    valid[[10, 11, 40]] = False  # held frames: compared with drpose's FK, not with the input
    poses[25, 3] = np.nan
    figures = check_prediction(write_prediction(tmp_path / "p.npz", poses, valid), tmp_path, blender, SCRIPT)
    assert figures["frames"] == 50 and figures["frames_compared_with_prediction"] == 46
    assert figures["client_vs_fk_max_mm"] <= 1.0, figures
    assert figures["client_vs_prediction_max_mm"] <= figures["rescaled_vs_prediction_max_mm"] + 1.0, figures
    assert figures["rescaled_vs_prediction_max_mm"] > 1.0, figures  # the jittered bones did need rescaling
    assert figures["bone_direction_max_deg"] <= 0.5, figures
