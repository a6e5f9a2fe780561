"""Property: mutated VideoPose3D file pairs (3D positions, 2D keypoints with metadata) either read into
finite, well-shaped rows or raise PoseDataError naming one of the two files. Profiles: tests/fuzzing.py."""

from __future__ import annotations

import io
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st

from drpose.data.validation import PoseDataError
from drpose.data.videopose import videopose_arrays
from drpose.data.videopose_files import load_videopose_files
from drpose.geometry.calibration import load_cameras, packaged_h36m_cameras

from fuzzing import assert_finite, check_contract, mutated, mutated_bytes

CAMERAS = load_cameras(packaged_h36m_cameras())
RNG = np.random.default_rng(1)
CLIPS = {"S1": {"Walking": 6, "Eating 1": 5}, "S9": {"Walking": 4}}
DOC_3D = {"positions_3d": {s: {a: RNG.uniform(-1, 1, (n, 32 if s == "S1" else 17, 3)).astype(np.float32)
                               for a, n in c.items()} for s, c in CLIPS.items()}}
DOC_2D = {"positions_2d": {s: {a: [RNG.uniform(0, 1000, (n, 17, 2)).astype(np.float32) for _ in range(4)]
                               for a, n in c.items()} for s, c in CLIPS.items()},
          "metadata": {"layout_name": "h36m", "num_joints": 17,
                       "keypoints_symmetry": [[4, 5, 6, 11, 12, 13], [1, 2, 3, 14, 15, 16]]}}


def npz_bytes(doc) -> bytes:
    """``np.savez`` of a dict of entries (dicts pickled, as VideoPose3D does); other values as one array."""
    buf = io.BytesIO()
    if isinstance(doc, dict):
        np.savez(buf, **{str(k): _entry(v) for k, v in doc.items()})
    else:
        np.savez(buf, _entry(doc))
    return buf.getvalue()


def _entry(value) -> np.ndarray:
    if isinstance(value, np.ndarray):
        return value
    out = np.empty((), dtype=object)
    out[()] = value
    return out


@st.composite
def file_pairs(draw):
    """(3D file bytes, 2D file bytes): one or both mutated, in structure and/or bytes."""
    raws = []
    for doc in (DOC_3D, DOC_2D):
        edit = draw(st.sampled_from(["none", "structure", "structure", "bytes", "both"]))
        if edit in ("structure", "both"):
            doc = draw(mutated(doc, numpy=True))
        raw = npz_bytes(doc)
        raws.append(draw(mutated_bytes(raw)) if edit in ("bytes", "both") else raw)
    return tuple(raws)


def _read(f3: Path, f2: Path):
    return videopose_arrays(load_videopose_files(f3, f2), CAMERAS, subjects=["S1", "S9"], units_to_m=1.0)


def _check(arrays) -> None:
    n = len(arrays.pose_2d)
    assert n > 0
    for name, shape in (("pose_2d", (n, 17, 2)), ("pose_3d", (n, 17, 3)), ("root", (n, 3)),
                        ("camera", (n, 9)), ("resolution", (n, 2))):
        assert_finite(name, getattr(arrays, name), shape)


@given(file_pairs())
@example((npz_bytes(DOC_3D)[:-30], npz_bytes(DOC_2D)))  # truncated archive
@example((npz_bytes(DOC_3D), npz_bytes({**DOC_2D, "metadata": {"keypoints_symmetry": [[4, "x"], [1]]}})))
@example((npz_bytes({"positions_3d": {**DOC_3D["positions_3d"], 7: {}}}), npz_bytes(DOC_2D)))  # int subject
@example((npz_bytes(DOC_3D), npz_bytes({**DOC_2D, "metadata": {"keypoints_symmetry": np.arange(3)}})))  # array
# 74cf177: a keypoints_symmetry of arrays was compared elementwise (bare ValueError: truth value ambiguous,
# operands could not be broadcast), and a ragged pose sequence failed in np.asarray (inhomogeneous shape)
@example((npz_bytes(DOC_3D), npz_bytes({**DOC_2D, "metadata": {**DOC_2D["metadata"], "keypoints_symmetry": [
    np.array(list("abcdef")), np.array(list("abcdef"))]}})))
@example((npz_bytes(DOC_3D), npz_bytes({**DOC_2D, "metadata": {**DOC_2D["metadata"], "keypoints_symmetry": [
    np.reshape(side, (3, 2)) for side in DOC_2D["metadata"]["keypoints_symmetry"]]}})))
@example((npz_bytes({"positions_3d": {**DOC_3D["positions_3d"], "S9": {"Walking": [np.zeros((17, 3)),
                                                                                  np.zeros((16, 3))]}}}),
          npz_bytes(DOC_2D)))
@example((npz_bytes(DOC_3D), npz_bytes({**DOC_2D, "positions_2d": {**DOC_2D["positions_2d"], "S9": {
    "Walking": [np.zeros((4, 17, 2))] * 3 + [[np.zeros((17, 2)), np.zeros((16, 2))]]}}})))
def test_videopose_pairs_read_or_name_the_file(pair) -> None:
    with tempfile.TemporaryDirectory() as folder:
        f3, f2 = Path(folder) / "data_3d.npz", Path(folder) / "data_2d.npz"
        f3.write_bytes(pair[0])
        f2.write_bytes(pair[1])
        check_contract(lambda: _read(f3, f2), [f3, f2], PoseDataError, _check)


def test_unmutated_pair_reads() -> None:
    with tempfile.TemporaryDirectory() as folder:
        f3, f2 = Path(folder) / "data_3d.npz", Path(folder) / "data_2d.npz"
        f3.write_bytes(npz_bytes(DOC_3D))
        f2.write_bytes(npz_bytes(DOC_2D))
        arrays = _read(f3, f2)
        assert len(arrays.pose_2d) == 4 * (6 + 5 + 4)
