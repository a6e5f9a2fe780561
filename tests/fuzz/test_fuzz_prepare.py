"""Property: mutated release files given to ``drpose-prepare`` (3DHP ``annot_data.mat`` = HDF5, Human3.6M
``D3_Positions`` CDF) either read into finite, well-shaped arrays or raise a ValueError naming the file.
Profiles: tests/fuzzing.py."""

from __future__ import annotations

import signal
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st

from drpose.prepare.h36m import CdfError, read_pose_cdf
from drpose.prepare.mpi3dhp import read_annotations

from fuzzing import assert_finite, check_file_contract, mutated, mutated_bytes

h5py = pytest.importorskip("h5py")
cdfwrite = pytest.importorskip("cdflib.cdfwrite")
cdfread = pytest.importorskip("cdflib.cdfread")

RNG = np.random.default_rng(2)
FRAMES = 6
MAT = {  # MATLAB shapes; HDF5 stores them reversed
    "annot2": RNG.uniform(0, 2048, (2, 17, 1, FRAMES)),
    "annot3": RNG.uniform(-1500, 5000, (3, 17, 1, FRAMES)),
    "univ_annot3": RNG.uniform(-1500, 5000, (3, 17, 1, FRAMES)),
    "valid_frame": (np.arange(FRAMES) % 3 != 0).astype(np.float64).reshape(1, FRAMES),
}
CDF = {"Pose": RNG.uniform(-2000, 2000, (1, FRAMES, 96)).round(1)}


def write_mat(path: Path, doc) -> None:
    with h5py.File(path, "w") as f:
        for key, value in (doc.items() if isinstance(doc, dict) else [("annot2", doc)]):
            key = str(key) or "_"
            if isinstance(value, dict):
                f.create_group(key)
                continue
            try:
                arr = np.asarray(value)
            except ValueError:
                arr = np.asarray(repr(value))
            if arr.dtype.kind in "OU":
                arr = np.asarray(repr(value).encode())
            f.create_dataset(key, data=np.ascontiguousarray(arr.T))


def mat_bytes(doc) -> bytes:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "m.mat"
        try:
            write_mat(path, doc)
        except (ValueError, TypeError):  # a name or a value HDF5 cannot store: not a file a user can have
            assume(False)
        return path.read_bytes()


_CDF_TYPES = {"f": "CDF_DOUBLE", "i": "CDF_INT8", "u": "CDF_UINT1", "b": "CDF_UINT1"}


def cdf_bytes(doc) -> bytes:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "p.cdf"
        cdf = cdfwrite.CDF(str(path), cdf_spec={"Majority": "Row_major"}, delete=True)
        cdf.write_globalattrs({})
        for key, value in (doc.items() if isinstance(doc, dict) else []):
            arr = np.asarray(value) if isinstance(value, np.ndarray) else None
            if arr is None or arr.dtype.kind not in _CDF_TYPES or arr.ndim < 2 or not arr.size or not str(key):
                continue  # a variable this writer cannot store is left out (a dropped variable)
            spec = {"Variable": str(key), "Data_Type": getattr(cdfwrite.CDF, _CDF_TYPES[arr.dtype.kind]),
                    "Num_Elements": 1, "Rec_Vary": True, "Dim_Sizes": list(arr.shape[1:])}
            try:
                cdf.write_var(spec, var_attrs={}, var_data=arr.astype(np.float64 if arr.dtype.kind == "f" else arr.dtype))
            except Exception:  # noqa: BLE001 - the writer's limits, not the reader's
                assume(False)
        cdf.close()
        return path.read_bytes()


@st.composite
def files(draw, seed, to_bytes):
    edit = draw(st.sampled_from(["structure", "structure", "structure", "bytes", "both"]))
    doc = draw(mutated(seed, numpy=True)) if edit != "bytes" else seed
    raw = to_bytes(doc)
    return draw(mutated_bytes(raw)) if edit != "structure" else raw


@st.composite
def int_fields(draw, raw: bytes) -> bytes:
    """``raw`` with 1..3 big-endian 4- or 8-byte integers (the counts, sizes and offsets of a CDF's records)
    overwritten by boundary values: zero, negative, huge, about the file's size."""
    out = bytearray(raw)
    for _ in range(draw(st.integers(1, 3))):
        width = draw(st.sampled_from([4, 8]))
        at = draw(st.integers(0, max(len(out) - width, 0)))
        value = draw(st.sampled_from([0, 1, -1, 2, 2**31 - 1, -(2**31), 2**28 + 2, 2**16, len(out), len(out) - 8,
                                      len(out) + 1, 2 * len(out), 2_400_000]))
        out[at:at + width] = value.to_bytes(width, "big", signed=True)
    return bytes(out)


@st.composite
def cdf_files(draw):
    """Mutated CDF files: structure and byte edits (``files``), or integer fields of a valid file set to
    boundary values (a byte flip rarely lands on the one count that matters)."""
    if draw(st.integers(0, 3)) == 0:
        return draw(int_fields(cdf_bytes(CDF)))
    return draw(files(CDF, cdf_bytes))


def _check_3dhp(out) -> None:
    n = len(out["valid"])
    assert out["valid"].dtype == bool and out["valid"].shape == (n,)
    assert_finite("data_3d (valid frames)", out["data_3d"][out["valid"]], (None, 17, 3))
    assert_finite("data_2d (valid frames)", out["data_2d"][out["valid"]], (None, 17, 2))
    assert out["data_3d"].shape == (n, 17, 3) and out["data_2d"].shape == (n, 17, 2)


# The most data a file of n bytes can hold: n bytes, or n x 1032 if it is gzip-compressed (deflate's largest
# expansion ratio). cdflib allocates (and zero-fills) the whole declared variable before reading it.
GZIP_MAX_RATIO = 1032


@contextmanager
def cdf_allocation_guard(path: Path) -> Iterator[list[int]]:
    """While active, cdflib's variable assembly (``CDF._read_vvrs``, which allocates records x record size
    bytes up front) is refused when asked for more than the file could hold even compressed; the sizes it was
    asked for are listed in the yielded list. Nothing is allocated for a refused request."""
    original = cdfread.CDF._read_vvrs
    limit = GZIP_MAX_RATIO * path.stat().st_size

    def guarded(self, vdr, vvr_offs, vvr_start, vvr_end, startrec, endrec):
        try:
            asked = cdfread.CDF._type_size(vdr.data_type, vdr.num_elements) * self._num_values(vdr) * (
                endrec - startrec + 1)
        except Exception:  # noqa: BLE001 - cdflib raises it again below
            asked = 0
        if asked > limit:
            requests.append(asked)
            raise MemoryError(f"allocation guard: {asked} bytes refused")
        return original(self, vdr, vvr_offs, vvr_start, vvr_end, startrec, endrec)

    requests: list[int] = []
    with mock.patch.object(cdfread.CDF, "_read_vvrs", guarded):
        yield requests


SECONDS_PER_FILE = 10  # a few-kB file; a damaged count once made cdflib loop 2**28 times


def read_pose_cdf_guarded(path: Path):
    """``read_pose_cdf`` that fails (AssertionError, a contract violation) if it let cdflib allocate more
    variable data than the file can hold, or ran longer than ``SECONDS_PER_FILE``, whatever it raised."""
    stopped: list[bool] = []

    def stop(signum, frame):
        stopped.append(True)
        raise TimeoutError("time guard")

    timed = signal.getitimer(signal.ITIMER_REAL)[0] == 0  # leave an alarm someone else set (pytest-timeout) alone
    if timed:
        previous = signal.signal(signal.SIGALRM, stop)
        signal.setitimer(signal.ITIMER_REAL, SECONDS_PER_FILE)
    with cdf_allocation_guard(path) as requests:
        try:
            return read_pose_cdf(path)
        finally:
            if timed:
                signal.setitimer(signal.ITIMER_REAL, 0)
                signal.signal(signal.SIGALRM, previous)
            if requests:
                raise AssertionError(f"{path}: cdflib was asked to allocate {requests[0]:,} bytes of variable "
                                     f"data from a {path.stat().st_size:,}-byte file")
            if stopped:
                raise AssertionError(f"{path}: still reading after {SECONDS_PER_FILE} s")


def with_field(raw: bytes, offset: int, value: int) -> bytes:
    """``raw`` (a CDF 3 file from ``cdf_bytes``) with the 4-byte field at ``offset`` bytes from the start of
    the 'Pose' variable record (VDR) set to ``value`` (CDF internal format, section 2.10: +24 MaxRec, the
    last record number; +340 zNumDims)."""
    vdr = raw.index(b"Pose\x00") - 84  # the name field starts 84 bytes into the VDR
    return raw[:vdr + offset] + value.to_bytes(4, "big", signed=True) + raw[vdr + offset + 4:]


MAX_REC, Z_NUM_DIMS = 24, 340


def _check_cdf(pose) -> None:
    assert_finite("Pose", pose, (None, 32, 3))
    assert len(pose) > 0


@given(files(MAT, mat_bytes))
@example(mat_bytes({**MAT, "annot2": np.full((2, 17, 1, FRAMES), np.nan)}))  # NaN in valid frames
@example(mat_bytes({k: v for k, v in MAT.items() if k != "valid_frame"}))  # was KeyError
@example(mat_bytes(MAT)[:-100])  # truncated HDF5: was OSError
@example(mat_bytes({**MAT, "annot3": np.asarray([[b"ab"]])}))  # strings
@example(mat_bytes(MAT).replace(b"valid_frame", b"\xf6alid_frame", 1))  # a non-UTF-8 name: was TypeError (seed 41)
def test_3dhp_mat_reads_or_names_the_file(raw) -> None:
    check_file_contract(raw, "annot_data.mat", read_annotations, ValueError, _check_3dhp)


@given(cdf_files())
@example(cdf_bytes({"Angles": CDF["Pose"]}))  # was KeyError
@example(cdf_bytes({"Pose": np.full((1, FRAMES, 96), np.inf)}))  # non-finite
@example(cdf_bytes(CDF)[:-200])  # truncated
@example(with_field(cdf_bytes(CDF), MAX_REC, 2_400_000 - 1))  # 2.4 M records x 4,608 bytes: cdflib asked for 11 GB
@example(with_field(cdf_bytes(CDF), Z_NUM_DIMS, 0x10000002))  # 2**28 + 2 dimensions: cdflib looped for minutes
def test_h36m_cdf_reads_or_names_the_file(raw) -> None:
    check_file_contract(raw, "Walking.cdf", read_pose_cdf_guarded, CdfError, _check_cdf)


def test_unmutated_seeds_read() -> None:
    with tempfile.TemporaryDirectory() as folder:
        (Path(folder) / "a.mat").write_bytes(mat_bytes(MAT))
        _check_3dhp(read_annotations(Path(folder) / "a.mat"))
        (Path(folder) / "p.cdf").write_bytes(cdf_bytes(CDF))
        np.testing.assert_allclose(read_pose_cdf(Path(folder) / "p.cdf"), CDF["Pose"].reshape(-1, 32, 3) / 1000,
                                   rtol=1e-6)
