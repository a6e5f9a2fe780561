"""Property: a mutated camera calibration JSON (the packaged Human3.6M file as seed) either loads into
cameras with finite, well-shaped parameters or raises a ValueError naming the file. Profiles:
tests/fuzzing.py."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st

from drpose.geometry.calibration import load_cameras, packaged_h36m_cameras

from fuzzing import assert_finite, check_file_contract, mutated, mutated_bytes

SEED = json.loads(packaged_h36m_cameras().read_text())


@st.composite
def camera_files(draw) -> bytes:
    edit = draw(st.sampled_from(["structure", "structure", "structure", "bytes", "both"]))
    doc = draw(mutated(SEED)) if edit != "bytes" else SEED
    raw = json.dumps(doc).encode()
    return draw(mutated_bytes(raw)) if edit != "structure" else raw


def _check(cameras) -> None:
    assert isinstance(cameras, dict) and cameras
    for subject, cams in cameras.items():
        assert isinstance(subject, str) and cams
        for cam in cams:
            assert_finite("center", cam.center, (2,))
            assert_finite("focal_length", cam.focal_length, (2,))
            assert min(cam.focal_length) > 0
            assert_finite("radial", cam.radial, (3,))
            assert_finite("tangential", cam.tangential, (2,))
            assert_finite("orientation", cam.orientation, (4,))
            assert abs(np.linalg.norm(cam.orientation) - 1) < 1e-3, "orientation is not a unit quaternion"
            assert_finite("translation", cam.translation, (3,))
            assert isinstance(cam.res_w, int) and cam.res_w > 0 and isinstance(cam.res_h, int) and cam.res_h > 0
            assert_finite("intrinsic_vector", cam.intrinsic_vector(), (9,))


def _without(key: str) -> bytes:
    return json.dumps({k: v for k, v in SEED.items() if k != key}).encode()


def _first_intrinsic(**change) -> bytes:
    return json.dumps({**SEED, "intrinsics": [{**SEED["intrinsics"][0], **change}, *SEED["intrinsics"][1:]]}).encode()


@given(camera_files())
@example(_without("extrinsics"))  # was KeyError
@example(_first_intrinsic(res_w="wide"))  # was a bare int() ValueError
@example(_first_intrinsic(center={"x": 1}))  # was a tuple of dict keys
@example(_first_intrinsic(focal_length=[1.7e308, 1.7e308]))  # f * 2 / w overflowed to inf
@example(json.dumps({**SEED, "extrinsics": {}}).encode())  # no subject: loaded as no cameras
def test_camera_files_load_or_name_the_file(raw) -> None:
    check_file_contract(raw, "cameras.json", load_cameras, ValueError, _check)


def test_unmutated_seed_loads() -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "cameras.json"
        path.write_text(json.dumps(SEED))
        _check(load_cameras(path))
