"""``drpose-prepare check``: good folders pass, broken ones say exactly what is wrong."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from drpose.prepare import cli
from drpose.prepare.check import check_folder
from drpose.protocols import CMU_SUBJECTS

from helpers import exit_code

cdfwrite = pytest.importorskip("cdflib.cdfwrite")

REPO = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("DRPOSE_SHARED", REPO.parent / "shared"))
SUBJECTS = ("S1", "S5", "S6", "S7", "S8", "S9", "S11")


def _write_cdf(path: Path, frames: int, seed: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pose = np.random.default_rng(seed).uniform(-1000, 1000, size=(1, frames, 96))
    pose[..., 2::3] += 5000  # in front of the cameras
    cdf = cdfwrite.CDF(str(path), cdf_spec={"Majority": "Row_major"}, delete=True)
    cdf.write_globalattrs({})
    cdf.write_var({"Variable": "Pose", "Data_Type": cdfwrite.CDF.CDF_FLOAT, "Num_Elements": 1, "Rec_Vary": True,
                   "Dim_Sizes": [frames, 96]}, var_attrs={}, var_data=pose.astype(np.float32))
    cdf.close()


@pytest.fixture(scope="module")
def h36m_prepared(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder made by ``drpose-prepare h36m --gt-2d`` from small CDF files of all seven subjects."""
    source = tmp_path_factory.mktemp("release")
    for s, subject in enumerate(SUBJECTS):
        for a, action in enumerate(("Walking", "Eating 1")):
            _write_cdf(source / subject / "MyPoseFeatures" / "D3_Positions" / f"{action}.cdf", 6 + a, 10 * s + a)
    out = tmp_path_factory.mktemp("prepared")
    assert cli.main(["h36m", "--source", str(source), "--output", str(out), "--gt-2d"]) == 0
    return out


@pytest.fixture()
def h36m(h36m_prepared: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "h36m"
    shutil.copytree(h36m_prepared, folder)
    return folder


def _edit(path: Path, key: str, change) -> None:
    with np.load(path, allow_pickle=True) as npz:
        data = {k: npz[k].item() if npz[k].dtype == object else npz[k] for k in npz.files}
    change(data[key])
    np.savez(path, **data)


def _run(folder: Path, capsys: pytest.CaptureFixture, *extra: str) -> tuple[int, str]:
    code = cli.main(["check", str(folder), *extra])
    return code, capsys.readouterr().out


def test_generated_h36m_folder_is_usable(h36m: Path, capsys: pytest.CaptureFixture) -> None:
    code, out = _run(h36m, capsys)
    assert code == 0, out
    assert "OK       data_3d_h36m.npz: 7 subjects, 14 actions" in out and "32 joints, 91 frames, m" in out
    assert "OK       data_2d_h36m_gt.npz: 4 cameras x 14 clips, 17 joints" in out
    assert out.rstrip().endswith("h36m: usable")


def test_missing_subject_and_2d_file(h36m: Path, capsys: pytest.CaptureFixture) -> None:
    _edit(h36m / "data_3d_h36m.npz", "positions_3d", lambda d: d.pop("S9"))
    (h36m / "data_2d_h36m_gt.npz").unlink()
    code, out = _run(h36m, capsys, "--dataset", "h36m")
    assert code == 1
    assert "MISSING  data_3d_h36m.npz: subjects S9 (expected S1, S5, S6, S7, S8, S9, S11)" in out
    assert ("MISSING  no 2D file data_2d_h36m_<source>.npz (e.g. data_2d_h36m_gt.npz, "
            "data_2d_h36m_cpn_ft_h36m_dbb.npz)") in out
    assert "h36m: NOT usable (2 problems)" in out


def test_broken_2d_file(h36m: Path, capsys: pytest.CaptureFixture) -> None:
    def damage(d: dict) -> None:
        d["S1"]["Walking"] = d["S1"]["Walking"][:3]  # 3 cameras
        d["S5"]["Walking"][2] = np.zeros((36, 17, 2), np.float32)  # 3D has 6 frames
        d["S6"]["Walking"][0] = d["S6"]["Walking"][0][:4]  # 2 frames short: truncated when loading
        d["S7"]["Eating 1"][1] = d["S7"]["Eating 1"][1][:, :16]
        del d["S8"]["Eating 1"]

    _edit(h36m / "data_2d_h36m_gt.npz", "positions_2d", damage)
    _edit(h36m / "data_2d_h36m_gt.npz", "metadata", lambda m: m.update(num_joints=16))
    code, out = _run(h36m, capsys)
    assert code == 1
    assert "ERROR    data_2d_h36m_gt.npz: metadata num_joints is 16, expected 17" in out
    assert "ERROR    data_2d_h36m_gt.npz: S1/Walking: 3 cameras, expected a list of 4" in out
    assert ("ERROR    data_2d_h36m_gt.npz: S5/Walking camera 2: 36 2D frames but 6 3D frames "
            "(differ by more than 10)") in out
    assert "ERROR    data_2d_h36m_gt.npz: S7/Eating 1 camera 1: shape (7, 16, 2), expected (N, 17, 2)" in out
    assert "MISSING  data_2d_h36m_gt.npz: S8/Eating 1 (present in the 3D file)" in out
    assert "NOTE     data_2d_h36m_gt.npz: 2D and 3D frame counts differ by at most 10 in 1 views" in out
    assert "S6/Walking camera 0 (4 vs 6)" in out
    assert "h36m: NOT usable (5 problems)" in out


def test_small_frame_difference_alone_is_usable(h36m: Path, capsys: pytest.CaptureFixture) -> None:
    _edit(h36m / "data_2d_h36m_gt.npz", "positions_2d", lambda d: d["S9"]["Walking"].__setitem__(
        3, d["S9"]["Walking"][3][:5]))
    code, out = _run(h36m, capsys, "--max-frame-diff", "1")
    assert code == 0 and "S9/Walking camera 3 (5 vs 6)" in out
    code, out = _run(h36m, capsys, "--max-frame-diff", "0")
    assert code == 1 and "S9/Walking camera 3: 5 2D frames but 6 3D frames (differ by more than 0)" in out


def test_broken_3d_file(h36m: Path, capsys: pytest.CaptureFixture) -> None:
    def damage(d: dict) -> None:
        d["S1"]["Walking"][2, 3, 1] = np.nan
        d["S5"]["Walking"] = d["S5"]["Walking"][:, :17]
        d["S6"]["Walking"] = d["S6"]["Walking"] * 1000  # millimetres

    _edit(h36m / "data_3d_h36m.npz", "positions_3d", damage)
    code, out = _run(h36m, capsys)
    assert code == 1
    assert "ERROR    data_3d_h36m.npz: S1/Walking: 1 non-finite values" in out
    assert "ERROR    data_3d_h36m.npz: S5/Walking: shape (6, 17, 3), expected (N, 32, 3) with N > 0" in out
    assert "looks like millimetres, expected metres" in out
    (h36m / "data_3d_h36m.npz").write_bytes(b"garbage")
    code, out = _run(h36m, capsys, "--dataset", "h36m")
    assert code == 1 and "ERROR    data_3d_h36m.npz: cannot be read as .npz" in out
    assert "NOTE     data_2d_h36m_gt.npz: not checked against the 3D file" in out


def _write_3dhp(folder: Path, change=None) -> None:
    rng = np.random.default_rng(0)
    data = {}
    for k, ts in enumerate(("TS1", "TS2", "TS3", "TS4", "TS5", "TS6")):
        n = 8 + k
        data[ts] = {"valid": np.arange(n) % 4 != 0, "data_3d": rng.uniform(-900, 4000, (n, 17, 3)).astype(np.float32),
                    "data_2d": rng.uniform(0, 2048, (n, 17, 2)).astype(np.float32)}
    if change:
        change(data)
    folder.mkdir(parents=True, exist_ok=True)
    np.savez(folder / "data_test_3dhp.npz", data=data)


def test_3dhp_good_and_broken(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    _write_3dhp(tmp_path / "good")
    code, out = _run(tmp_path / "good", capsys)
    assert code == 0 and "OK       data_test_3dhp.npz: TS3: 7 valid of 10 frames" in out
    assert "NOTE     data_train_3dhp.npz: absent" in out

    def damage(data: dict) -> None:
        del data["TS3"]
        data["TS2"]["data_2d"] = data["TS2"]["data_2d"][:, :16]
        data["TS1"]["valid"] = data["TS1"]["valid"][:5]
        data["TS5"]["data_3d"] = data["TS5"]["data_3d"] / 1000
        data["TS6"]["data_3d"][1, 0, 0] = np.inf  # a valid frame
        data["TS4"]["data_3d"][0, 0, 0] = np.nan  # an invalid frame: ignored

    _write_3dhp(tmp_path / "bad", damage)
    code, out = _run(tmp_path / "bad", capsys, "--dataset", "3dhp")
    assert code == 1
    assert "MISSING  data_test_3dhp.npz: sequences TS3" in out
    assert "ERROR    data_test_3dhp.npz: TS2 data_2d (valid frames): shape (6, 16, 2), expected (N, 17, 2)" in out
    assert "ERROR    data_test_3dhp.npz: TS1: frame counts differ: {'valid': 5, 'data_3d': 8, 'data_2d': 8}" in out
    assert "ERROR    data_test_3dhp.npz: TS5 data_3d: coordinates below 50: looks like metres" in out
    assert "ERROR    data_test_3dhp.npz: TS6 data_3d (valid frames): 1 non-finite values" in out
    assert "OK       data_test_3dhp.npz: TS4: 8 valid of 11 frames" in out


def _cameras_json(subjects) -> dict:
    intrinsic = {"center": [500.0, 500.0], "focal_length": [1145.0, 1144.0], "radial_distortion": [0.0, 0.0, 0.0],
                 "tangential_distortion": [0.0, 0.0], "res_w": 1000, "res_h": 1002}
    extr = [{"orientation": [1.0, 0.0, 0.0, 0.0], "translation": [0.0, 0.0, -5000.0]}] * 4
    return {"intrinsics": [intrinsic] * 4, "extrinsics": {s: extr for s in subjects}}


def test_cmu_broken_folder(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    pose = np.random.default_rng(1).uniform(-800, 1800, (5, 17, 3)).astype(np.float32)
    positions = {s: {"Walk 1": pose} for s in CMU_SUBJECTS if s != "CMU49"}
    np.savez(tmp_path / "data_3d_cmu.npz", positions_3d=positions, metadata=json.dumps({"units": "mm"}))
    views = {s: {"Walk 1": [pose[..., :2]] * 4} for s in positions}
    meta = {"layout_name": "h36m", "num_joints": 17,
            "keypoints_symmetry": [[4, 5, 6, 11, 12, 13], [1, 2, 3, 14, 15, 16]]}
    np.savez(tmp_path / "data_2d_cmu_gt.npz", positions_2d=views, metadata=meta)
    (tmp_path / "cameras.json").write_text(json.dumps(_cameras_json([s for s in positions if s != "CMU11"])))
    code, out = _run(tmp_path, capsys)
    assert code == 1
    assert "MISSING  data_3d_cmu.npz: subjects CMU49 (expected CMU35, CMU49," in out
    assert "OK       data_2d_cmu_gt.npz: 4 cameras x 7 clips" in out
    assert "MISSING  cameras.json: no extrinsics for subjects CMU11" in out
    (tmp_path / "cameras.json").unlink()
    code, out = _run(tmp_path, capsys)
    assert "MISSING  cameras.json: file not found" in out


@pytest.mark.skipif(not (SHARED / "data" / "cmu" / "data_3d_cmu.npz").is_file(),
                    reason=f"CMU benchmark not found under {SHARED} (set DRPOSE_SHARED)")
def test_shared_cmu_benchmark_is_usable() -> None:
    report = check_folder(SHARED / "data" / "cmu", "cmu")["cmu"]
    assert report.usable, report.render()
    assert any("8 subjects, 75 actions" in m and "22403 frames, mm" in m for _, m in report.lines)


def test_unknown_folder_contents(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert exit_code(cli.main, ["check", str(tmp_path)]) == 2  # a user mistake
    err = capsys.readouterr().err
    assert "cannot tell the dataset: none of data_3d_h36m.npz, data_test_3dhp.npz, data_3d_cmu.npz" in err
    code, out = _run(tmp_path, capsys, "--dataset", "cmu")
    assert code == 1 and "MISSING  data_3d_cmu.npz: file not found" in out
    assert "MISSING  no 2D file data_2d_cmu_<source>.npz" in out
    assert exit_code(cli.main, ["check", str(tmp_path / "nowhere")]) == 2
    assert "folder not found" in capsys.readouterr().err


def test_3dhp_train_file(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    _write_3dhp(tmp_path)
    pose = np.ones((4, 17, 3), np.float32) * 1000

    def cam(n2d: int) -> dict:
        return {"data_3d": pose, "data_2d": np.ones((n2d, 17, 2), np.float32)}

    np.savez(tmp_path / "data_train_3dhp.npz", data={"S1 Seq1": [{0: cam(4), 1: cam(4)}]})
    code, out = _run(tmp_path, capsys)
    assert code == 0 and "OK       data_train_3dhp.npz: 1 sequences" in out
    np.savez(tmp_path / "data_train_3dhp.npz", data={"S1 Seq1": [{0: cam(4), 2: cam(3)}], "S1 Seq2": {0: cam(4)}})
    code, out = _run(tmp_path, capsys)
    assert code == 1
    assert "ERROR    data_train_3dhp.npz: S1 Seq1 camera 2: 3 2D frames but 4 3D frames" in out
    assert "ERROR    data_train_3dhp.npz: S1 Seq2: expected [{camera: {data_3d, data_2d}}]" in out
