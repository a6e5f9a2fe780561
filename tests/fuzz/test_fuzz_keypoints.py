"""Property: every mutated keypoint file (the five formats of docs/keypoints.md) either loads into finite,
well-shaped H36M-17 keypoints or raises a ValueError that names the file. Profiles: tests/fuzzing.py."""

from __future__ import annotations

import io
import json
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st

from drpose.inference import load_keypoints

from fuzzing import assert_finite, check_file_contract, mutated, mutated_bytes

N = 4
RNG = np.random.default_rng(0)
POINTS = np.concatenate([RNG.uniform(100, 900, (N, 17, 2)), RNG.uniform(0.2, 1.0, (N, 17, 1))], axis=-1)
INTRINSICS = {"focal_length": [1145.0, 1143.8], "center": [512.5, 515.4]}


def _coco(frame: int, person: int = 0) -> list[float]:
    return [round(float(v), 3) for v in POINTS[frame] .reshape(-1) + 7 * person]


RECORDS = [{"image_id": f, "keypoints": _coco(f), "score": 0.9} for f in range(N)] + [
    {"image_id": 1, "keypoints": _coco(1, person=1), "score": 0.5}]
COCO_DATASET = {"images": [{"id": f, "width": 1000, "height": 1002} for f in range(N)],
                "annotations": RECORDS, "intrinsics": INTRINSICS}
KEYPOINT_DICT = {"width": 1000, "height": 1002, "layout": "h36m17", "keypoints": POINTS.round(3).tolist(),
                 "frame_ids": [f"img_{f}.jpg" for f in range(N)], "intrinsics": INTRINSICS}
NPZ = {"keypoints": POINTS, "width": np.array(1000), "height": np.array(1002), "layout": np.array("coco17"),
       "frame_ids": np.arange(N), "focal_length": np.array(1145.0), "center": np.array([512.5, 515.4])}
JSON_SEEDS = {"records": RECORDS, "coco_dataset": COCO_DATASET, "keypoint_dict": KEYPOINT_DICT}


def _npz_bytes(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _npy_bytes(array) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _as_array(value):
    try:
        return np.asarray(value)
    except ValueError:  # ragged lists
        return np.array(value if isinstance(value, list) else [value], dtype=object)


@st.composite
def keypoint_files(draw):
    """(suffix, file bytes, layout argument, width argument, height argument)."""
    fmt = draw(st.sampled_from([*JSON_SEEDS, "npy", "npz"]))
    structure = draw(st.sampled_from([True, True, True, False]))
    if fmt in JSON_SEEDS:
        doc = draw(mutated(JSON_SEEDS[fmt])) if structure else JSON_SEEDS[fmt]
        suffix, raw = ".json", json.dumps(doc).encode()
    elif fmt == "npy":
        suffix, raw = ".npy", _npy_bytes(_as_array(draw(mutated(POINTS, numpy=True))) if structure else POINTS)
    else:
        doc = draw(mutated(NPZ, numpy=True)) if structure else NPZ
        if isinstance(doc, dict):
            raw = _npz_bytes({str(k): _as_array(v) for k, v in doc.items()})
        else:
            raw = _npy_bytes(_as_array(doc))  # a .npy written under a .npz name
        suffix = ".npz"
    if not structure or draw(st.sampled_from([False, False, False, True])):
        raw = draw(mutated_bytes(raw))
    layout = draw(st.sampled_from(["h36m17" if fmt == "npy" else "auto"] * 3 + ["h36m17", "coco17"]))
    size = draw(st.sampled_from([(1000, 1002)] * 3 + [(None, None), (0, 5), (1000.5, 1002)]))
    return suffix, raw, layout, *size


def _check(kp) -> None:
    n = len(kp.xy)
    assert n > 0
    assert_finite("xy", kp.xy, (n, 17, 2))
    assert_finite("conf", kp.conf, (n, 17))
    assert len(kp.frame_ids) == n
    assert isinstance(kp.width, int) and kp.width > 0 and isinstance(kp.height, int) and kp.height > 0
    assert kp.source_layout in ("coco17", "h36m17")
    if kp.intrinsics is not None:
        assert_finite("focal_length", kp.intrinsics.focal_length, (2,))
        assert_finite("center", kp.intrinsics.center, (2,))
        assert min(kp.intrinsics.focal_length) > 0


TRUNCATED_NPZ = _npz_bytes(NPZ)[:-40]
DICT_INTRINSICS = json.dumps({**KEYPOINT_DICT, "intrinsics": {"focal_length": {"f": 1}, "center": [1, 2]}}).encode()
LAYOUT_OF_SIZE_2 = _npz_bytes({**NPZ, "layout": np.array(["coco17", "h36m17"])})
RAGGED_CENTER = json.dumps({**KEYPOINT_DICT, "intrinsics": {"focal_length": 1000, "center": [[1, 2], [3]]}}).encode()
HUGE_WIDTH = json.dumps({**KEYPOINT_DICT, "width": -(2**63) - 1}).encode()  # beyond int64: numpy's isfinite refused it
HUGER_WIDTH = json.dumps({**KEYPOINT_DICT, "width": 10**400}).encode()  # beyond float64 too


@given(keypoint_files())
@example((".npz", TRUNCATED_NPZ, "auto", None, None))  # was zipfile.BadZipFile
@example((".json", DICT_INTRINSICS, "auto", None, None))  # was TypeError: float() argument ... not 'dict'
@example((".npz", LAYOUT_OF_SIZE_2, "auto", None, None))  # was "can only convert an array of size 1"
@example((".json", RAGGED_CENTER, "auto", None, None))  # was "inhomogeneous shape", no file named
@example((".json", HUGE_WIDTH, "auto", 1000, 1002))  # was TypeError from np.isfinite (make fuzz SEED=43)
@example((".json", HUGER_WIDTH, "auto", None, None))  # an integer no float holds
def test_keypoint_files_load_or_name_the_file(case) -> None:
    suffix, raw, layout, width, height = case
    check_file_contract(raw, f"keypoints{suffix}",
                        lambda path: load_keypoints(path, layout=layout, width=width, height=height), ValueError, _check)


def test_unmutated_seeds_load() -> None:
    """The seeds themselves are valid files (else the property would only ever see rejections)."""
    with tempfile.TemporaryDirectory() as folder:
        for name, doc in JSON_SEEDS.items():
            (Path(folder) / f"{name}.json").write_text(json.dumps(doc))
            kp = load_keypoints(Path(folder) / f"{name}.json", width=1000, height=1002)
            assert kp.xy.shape == (N, 17, 2)
        (Path(folder) / "k.npz").write_bytes(_npz_bytes(NPZ))
        assert load_keypoints(Path(folder) / "k.npz").source_layout == "coco17"
        (Path(folder) / "k.npy").write_bytes(_npy_bytes(POINTS))
        assert load_keypoints(Path(folder) / "k.npy", layout="h36m17", width=10, height=10).xy.shape == (N, 17, 2)
