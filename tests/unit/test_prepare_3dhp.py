"""``drpose-prepare 3dhp``: MATLAB v7.3 test annotations -> data_test_3dhp.npz."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from drpose.prepare import cli
from drpose.prepare.mpi3dhp import convert_test_set, read_annotations
from drpose.protocols import MPI3DHP_SEQUENCES as SEQUENCES

from helpers import exit_code

h5py = pytest.importorskip("h5py")


def matlab_annotations(frames: int, seed: int) -> dict[str, np.ndarray]:
    """Arrays with MATLAB's sizes: annot2 (2, 17, 1, N), annot3 / univ_annot3 (3, 17, 1, N), valid (1, N)."""
    rng = np.random.default_rng(seed)
    return {
        "annot2": rng.uniform(0, 2048, size=(2, 17, 1, frames)),
        "annot3": rng.uniform(-1500, 5000, size=(3, 17, 1, frames)),
        "univ_annot3": rng.uniform(-1500, 5000, size=(3, 17, 1, frames)),
        "valid_frame": (np.arange(frames) % 3 != 0).astype(np.float64).reshape(1, frames),
    }


def write_mat(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Store arrays the way MATLAB -v7.3 does: column-major, so HDF5 holds the transposed array."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        for key, value in arrays.items():
            f.create_dataset(key, data=np.ascontiguousarray(value.T))  # HDF5 dims = reversed MATLAB dims
            f[key].attrs["MATLAB_class"] = np.bytes_("double")


@pytest.fixture()
def test_set(tmp_path: Path) -> tuple[Path, dict[str, dict[str, np.ndarray]]]:
    root = tmp_path / "mpi_inf_3dhp_test_set"
    arrays = {ts: matlab_annotations(5 + k, k) for k, ts in enumerate(SEQUENCES)}
    for ts, a in arrays.items():
        write_mat(root / ts / "annot_data.mat", a)
    return root, arrays


def test_h5py_sees_reversed_matlab_shapes(test_set) -> None:
    root, _ = test_set
    with h5py.File(root / "TS1" / "annot_data.mat", "r") as f:
        assert f["annot2"].shape == (5, 1, 17, 2) and f["annot3"].shape == (5, 1, 17, 3)
        assert f["valid_frame"].shape == (5, 1)


def test_values_land_on_frame_joint_coordinate(test_set) -> None:
    root, arrays = test_set
    out = read_annotations(root / "TS2" / "annot_data.mat")
    a = arrays["TS2"]  # 6 frames
    assert out["data_2d"].shape == (6, 17, 2) and out["data_3d"].shape == (6, 17, 3)
    assert out["data_3d"].dtype == np.float32 and out["valid"].dtype == bool
    # MATLAB annot3(c, j, 1, f) is frame f, joint j, coordinate c.
    assert out["data_3d"][4, 14, 2] == pytest.approx(a["annot3"][2, 14, 0, 4], rel=1e-6)
    assert out["data_2d"][1, 0, 1] == pytest.approx(a["annot2"][1, 0, 0, 1], rel=1e-6)
    assert out["valid"].tolist() == [False, True, True, False, True, True]
    univ = read_annotations(root / "TS2" / "annot_data.mat", annotation_3d="univ_annot3")
    assert univ["data_3d"][4, 14, 2] == pytest.approx(a["univ_annot3"][2, 14, 0, 4], rel=1e-6)


def test_cli_writes_all_sequences(test_set, tmp_path: Path) -> None:
    root, arrays = test_set
    assert cli.main(["3dhp", "--source", str(root), "--output", str(tmp_path / "out")]) == 0
    with np.load(tmp_path / "out" / "data_test_3dhp.npz", allow_pickle=True) as npz:
        data = npz["data"].item()
        meta = json.loads(str(npz["metadata"]))
    assert sorted(data) == list(SEQUENCES)
    assert {ts: len(d["valid"]) for ts, d in data.items()} == {ts: 5 + k for k, ts in enumerate(SEQUENCES)}
    np.testing.assert_allclose(data["TS6"]["data_3d"], arrays["TS6"]["annot3"][:, :, 0].transpose(2, 1, 0),
                               rtol=1e-6)
    assert meta["data_3d_source"] == "annot3" and meta["resolution"]["TS5"] == [1920, 1080]
    assert meta["joints"][14] == "pelvis"


def test_errors_name_file_dataset_and_shape(test_set, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    root, arrays = test_set
    bad = dict(arrays["TS1"], annot3=arrays["TS1"]["annot3"].T)  # stored un-transposed
    write_mat(tmp_path / "a" / "annot_data.mat", bad)
    with pytest.raises(ValueError, match=r"annot_data.mat: dataset 'annot3' has shape \(3, 17, 1, 5\) as read by "
                                         r"h5py, expected \(N, 1, 17, 3\)"):
        read_annotations(tmp_path / "a" / "annot_data.mat")
    no_valid = {k: v for k, v in arrays["TS1"].items() if k != "valid_frame"}
    write_mat(tmp_path / "b" / "annot_data.mat", no_valid)
    with pytest.raises(ValueError, match=r"no dataset 'valid_frame' \(found: \['annot2', 'annot3', 'univ_annot3'\]\)"):
        read_annotations(tmp_path / "b" / "annot_data.mat")
    short = dict(arrays["TS1"], annot2=arrays["TS1"]["annot2"][..., :4])
    write_mat(tmp_path / "c" / "annot_data.mat", short)
    with pytest.raises(ValueError, match=r"frame counts differ between datasets: \{'valid_frame': 5, 'annot2': 4"):
        read_annotations(tmp_path / "c" / "annot_data.mat")
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "annot_data.mat").write_bytes(b"MATLAB 5.0 MAT-file")
    with pytest.raises(ValueError, match=r"not an HDF5 file \(the release's annot_data.mat is MATLAB v7.3"):
        read_annotations(tmp_path / "d" / "annot_data.mat")
    with pytest.raises(FileNotFoundError, match="annotation file not found: .*nowhere.mat"):
        read_annotations(tmp_path / "nowhere.mat")
    with pytest.raises(ValueError, match="annotation_3d must be one of"):
        read_annotations(tmp_path / "a" / "annot_data.mat", "annot9")
    with pytest.raises(FileNotFoundError, match="3DHP test-set folder not found"):
        convert_test_set(tmp_path / "no_folder")
    (root / "TS4" / "annot_data.mat").unlink()
    assert exit_code(cli.main, ["3dhp", "--source", str(root), "--output", str(tmp_path / "out")]) == 2  # a user mistake
    assert "missing TS4/annot_data.mat" in capsys.readouterr().err
