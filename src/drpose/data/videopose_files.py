"""The VideoPose3D file layout, read and checked: ``positions_3d`` = {subject: {action: (N, 32|17, 3) world}}
in one ``.npz`` and ``positions_2d`` = {subject: {action: [cameras x (N, 17, 2) pixels]}} (with ``metadata``)
in another; every message names the file and the key."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drpose.data.validation import PoseDataError, load_npz, require_known, require_mapping
from drpose.geometry.skeleton import LEFT, RIGHT


def action_category(action: str) -> str:
    """``"Walking 1"`` -> ``"Walking"``: the name before the first space."""
    return action.split(" ")[0]


@dataclass(frozen=True)
class VideoPoseFiles:
    """The 3D and 2D files of one dataset, read once and shared by every split."""

    file_3d: Path
    file_2d: Path
    positions_3d: Mapping[str, Mapping[str, Any]]
    positions_2d: Mapping[str, Mapping[str, Any]]
    metadata_2d: Any = None  # the 2D file's ``metadata`` (its ``noise``: the model of its detector-like errors)

    def clips(self, subject: str) -> list[str]:
        """Action names of ``subject`` in the 3D file, sorted."""
        require_known([subject], self.positions_3d, "subject", f"{self.file_3d} (positions_3d)")
        return sorted(self.positions_3d[subject])

    def categories(self) -> list[str]:
        """Sorted action categories over every subject of the 3D file (indices agree across splits)."""
        return sorted({action_category(a) for clips in self.positions_3d.values() for a in clips})


def load_videopose_files(file_3d: str | Path, file_2d: str | Path) -> VideoPoseFiles:
    """Open both files and check their top-level layout ({subject: {action: ...}})."""
    d3 = load_npz(file_3d, ["positions_3d"], "3D pose file")["positions_3d"]
    d2 = load_npz(file_2d, ["positions_2d"], "2D keypoint file", optional=["metadata"])
    for path, key, data in ((file_3d, "positions_3d", d3), (file_2d, "positions_2d", d2["positions_2d"])):
        require_mapping(data, f"{path}: '{key}'", "a dict {subject: {action: array}}")
        for subject, clips in data.items():
            require_mapping(clips, f"{path}: {key}[{subject!r}]", "a dict {action: array}")
            names = [subject, *clips]
            if not all(isinstance(n, str) for n in names):
                bad = next(n for n in names if not isinstance(n, str))
                raise PoseDataError(f"{path}: {key}[{subject!r}]: subject and action names must be strings, "
                                    f"found {bad!r}")
    _check_symmetry(Path(file_2d), d2.get("metadata"))
    return VideoPoseFiles(Path(file_3d), Path(file_2d), d3, d2["positions_2d"], d2.get("metadata"))


def _check_symmetry(path: Path, metadata: Any) -> None:
    """A 2D file whose metadata names other left/right joints is not in Human3.6M order."""
    if not isinstance(metadata, Mapping) or "keypoints_symmetry" not in metadata:
        return
    found = metadata["keypoints_symmetry"]
    try:
        sides = [sorted(int(j) for j in side) for side in found]
    except (TypeError, ValueError, OverflowError):
        sides = None  # not lists of joint indices: reported as found
    if sides != [sorted(LEFT), sorted(RIGHT)]:
        raise PoseDataError(
            f"{path}: metadata keypoints_symmetry is {found!r:.120}, expected the Human3.6M-17 layout "
            f"{[list(LEFT), list(RIGHT)]} (layout_name: {metadata.get('layout_name')!r})"
        )
