"""Property: mutated real CMU motion files (BVH, ASF skeleton, AMC motion; read from the shared data folder
at run time, cut to a few frames) either parse into finite, well-shaped values or raise the parser's error
(BvhError / AsfAmcError) naming the file. Profiles: tests/fuzzing.py."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given

from drpose.prepare.asf_amc import AsfAmcError, read_amc, read_asf
from drpose.prepare.bvh import BvhError, read_bvh

from conftest import shared_dir
from fuzzing import assert_finite, check_contract, mutated_text

RAW = shared_dir() / "data" / "cmu" / "raw"
FRAMES = 12
pytestmark = pytest.mark.skipif(not all((RAW / n).is_file() for n in ("01_01_cgspeed.bvh", "11.asf", "11_01.amc")),
                                reason=f"CMU raw files not found under {RAW} (set DRPOSE_SHARED)")


def _bvh_seed() -> str:
    """The real BVH with its first FRAMES frames only (the parser's work grows with the frame count)."""
    if not (RAW / "01_01_cgspeed.bvh").is_file():
        return ""
    lines = (RAW / "01_01_cgspeed.bvh").read_text().split("\n")
    at = lines.index("MOTION")
    return "\n".join([*lines[: at + 1], f"Frames: {FRAMES}", lines[at + 2], *lines[at + 3: at + 3 + FRAMES]]) + "\n"


def _amc_seed() -> str:
    if not (RAW / "11_01.amc").is_file():
        return ""
    lines = (RAW / "11_01.amc").read_text().split("\n")
    return "\n".join(lines[: lines.index(str(FRAMES + 1))]) + "\n"


BVH = _bvh_seed()
ASF = (RAW / "11.asf").read_text() if (RAW / "11.asf").is_file() else ""
AMC = _amc_seed()


def _check_bvh(motion) -> None:
    width = sum(len(n.channels) for n in motion.nodes)
    assert_finite("values", motion.values, (len(motion), width))
    assert np.isfinite(motion.frame_time) and motion.frame_time > 0 and np.isfinite(motion.fps)
    for j, node in enumerate(motion.nodes):
        assert_finite(f"{node.name} offset", node.offset, (3,))
        assert -1 <= node.parent < j


def _check_asf(skel) -> None:
    assert np.isfinite(skel.length_unit) and skel.length_unit > 0 and np.isfinite(skel.mm_per_unit)
    assert_finite("root position", skel.root_position, (3,))
    assert_finite("root orientation", skel.root_orientation, (3,))
    for bone in skel.bones:
        assert_finite(f"{bone.name} direction", bone.direction, (3,))
        assert_finite(f"{bone.name} axis", bone.axis, (3,))
        assert np.isfinite(bone.length) and bone.length >= 0
        assert all(np.isfinite(lim).all() or np.isinf(lim).any() for lim in bone.limits)


def _check_amc(motion) -> None:
    frames = len(motion)
    assert frames > 0
    _check_asf(motion.skeleton)
    for name, values in motion.values.items():
        assert_finite(name, values, (frames, None))


def _run(name: str, text: str, read, error, check) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / name
        path.write_bytes(text.encode("utf-8", errors="surrogatepass"))
        check_contract(lambda: read(path), path, error, check)


@given(mutated_text(BVH))
@example(BVH.replace("OFFSET 0.00000 0.00000 0.00000", "OFFSET nan 0 0", 1))  # NaN was parsed
@example(BVH.replace("Frame Time: .0083333", "Frame Time: inf"))  # fps 0
@example(BVH.replace("CHANNELS 6", "CHANNELS ²", 1))  # str.isdigit() accepts '²', int() does not
def test_bvh_parses_or_names_the_file(text) -> None:
    _run("clip.bvh", text, read_bvh, BvhError, _check_bvh)


@given(mutated_text(ASF))
@example(ASF.replace("length 0.45", "length 0"))  # one unit = 1/0 inch
@example(ASF.replace("length 2.56071", "length 1e999", 1))  # inf bone length
def test_asf_parses_or_names_the_file(text) -> None:
    _run("11.asf", text, read_asf, AsfAmcError, _check_asf)


@given(mutated_text(AMC))
@example(AMC.replace("root 12.2047", "root nan", 1))  # NaN was parsed
@example(AMC.replace("\n1\n", "\n²\n", 1))  # str.isdigit() accepts '²', int() does not
def test_amc_parses_or_names_the_file(text) -> None:
    skeleton = read_asf(RAW / "11.asf")
    _run("11_01.amc", text, lambda p: read_amc(p, skeleton), AsfAmcError, _check_amc)


def test_unmutated_seeds_parse() -> None:
    with tempfile.TemporaryDirectory() as folder:
        (Path(folder) / "a.bvh").write_text(BVH)
        assert len(read_bvh(Path(folder) / "a.bvh")) == FRAMES
        (Path(folder) / "a.amc").write_text(AMC)
        assert len(read_amc(Path(folder) / "a.amc", read_asf(RAW / "11.asf"))) == FRAMES
