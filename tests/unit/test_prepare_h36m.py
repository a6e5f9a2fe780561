"""``drpose-prepare h36m``: original-release CDF files -> VideoPose3D npz files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from drpose.prepare import cli
from drpose.prepare.h36m import CdfError, convert_3d, read_pose_cdf

from helpers import exit_code

cdfwrite = pytest.importorskip("cdflib.cdfwrite")

# The 17 joints kept from the 32 (written out by hand from the removed list of docs/method.md#human36m-data).
KEPT = [0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27]


def write_pose_cdf(path: Path, pose: np.ndarray, variable: str = "Pose", compress: int = 6) -> None:
    """A CDF in the release's layout: one record of (N, 96) values, millimetres (gzip level ``compress``,
    cdfwrite's default 6; 0: stored as is)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    cdf = cdfwrite.CDF(str(path), cdf_spec={"Majority": "Row_major"}, delete=True)
    cdf.write_globalattrs({})
    spec = {"Variable": variable, "Data_Type": cdfwrite.CDF.CDF_FLOAT, "Num_Elements": 1, "Rec_Vary": True,
            "Dim_Sizes": list(pose.shape[1:]), "Compress": compress}
    cdf.write_var(spec, var_attrs={}, var_data=pose.astype(np.float32))
    cdf.close()


def pose_for(frames: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-2000, 2000, size=(1, frames, 96)).round(1)  # mm


@pytest.fixture()
def source(tmp_path: Path) -> Path:
    root = tmp_path / "h36m"
    files = {
        "S1": ["Directions", "TakingPhoto 1", "WalkingDog", "_ALL", "_ALL 1"],
        "S11": ["Directions", "Walking"],
    }
    for s, (subject, names) in enumerate(files.items()):
        for a, name in enumerate(names):
            write_pose_cdf(root / subject / "MyPoseFeatures" / "D3_Positions" / f"{name}.cdf",
                           pose_for(4 + a, 10 * s + a))
    return root


def test_read_pose_cdf_reshapes_to_joints_and_converts_to_metres(tmp_path: Path) -> None:
    pose = pose_for(3, 0)
    write_pose_cdf(tmp_path / "a.cdf", pose)
    out = read_pose_cdf(tmp_path / "a.cdf")
    assert out.shape == (3, 32, 3) and out.dtype == np.float32
    # Joint j, coordinate c of frame f is value 3 j + c of that frame's row.
    assert out[2, 5, 1] == pytest.approx(pose[0, 2, 16] / 1000, abs=1e-6)
    assert out[0, 31, 2] == pytest.approx(pose[0, 0, 95] / 1000, abs=1e-6)


def test_names_renames_and_skips(source: Path) -> None:
    out = convert_3d(source, ("S1", "S11"))
    assert sorted(out["S1"]) == ["Directions", "Photo 1", "WalkDog"]  # _ALL files skipped
    assert sorted(out["S11"]) == ["Walking"]  # S11 Directions: corrupt video in the release
    assert sorted(convert_3d(source, ("S11",), keep_s11_directions=True)["S11"]) == ["Directions", "Walking"]
    np.testing.assert_allclose(out["S1"]["WalkDog"].reshape(1, -1, 96), pose_for(6, 2) / 1000, atol=1e-6)


def test_cli_writes_3d_and_projected_2d(source: Path, tmp_path: Path) -> None:
    cameras = tmp_path / "cams.json"
    intrinsic = {"center": [500.0, 500.0], "focal_length": [1000.0, 1000.0], "radial_distortion": [0.0, 0.0, 0.0],
                 "tangential_distortion": [0.0, 0.0], "res_w": 1000, "res_h": 1000}
    radial = dict(intrinsic, radial_distortion=[0.1, 0.0, 0.0])
    # Camera 0 at the origin looking along +z; camera 1 at z = 4 m turned 180 degrees about y (looks along -z).
    extrinsics = [{"orientation": [1, 0, 0, 0], "translation": [0, 0, 0]},
                  {"orientation": [0, 0, 1, 0], "translation": [0, 0, 4000]}]
    cameras.write_text(json.dumps({"intrinsics": [intrinsic, radial],
                                   "extrinsics": {"S1": extrinsics, "S11": extrinsics}}))
    pose = np.zeros((1, 2, 32, 3))
    pose[0, :, :, 2] = 2000.0  # every joint 2 m in front of camera 0
    pose[0, 1, 25] = [100.0, 200.0, 2000.0]  # frame 1, joint 25 (RShoulder, kept joint 14)
    write_pose_cdf(source / "S1" / "MyPoseFeatures" / "D3_Positions" / "Eating.cdf", pose.reshape(1, 2, 96))
    out = tmp_path / "out"
    argv = ["h36m", "--source", str(source), "--output", str(out), "--subjects", "S1", "S11", "--gt-2d",
            "--cameras", str(cameras)]
    assert cli.main(argv) == 0
    with np.load(out / "data_2d_h36m_gt.npz", allow_pickle=True) as npz:
        views = npz["positions_2d"].item()["S1"]["Eating"]
        meta = npz["metadata"].item()
    assert meta == {"layout_name": "h36m", "num_joints": 17,
                    "keypoints_symmetry": [[4, 5, 6, 11, 12, 13], [1, 2, 3, 14, 15, 16]]}
    assert len(views) == 2 and views[0].shape == (2, 17, 2) and views[0].dtype == np.float32
    # Pinhole: u = f x / z + c. Joint (0.1, 0.2, 2) m -> (550, 600); the axis point -> the centre.
    np.testing.assert_allclose(views[0][1, 14], [550.0, 600.0], atol=1e-3)
    np.testing.assert_allclose(views[0][0], np.full((17, 2), 500.0), atol=1e-3)
    # Camera 1 sees (x, y, z - 4) turned about y: (-0.1, 0.2, 2); k1 = 0.1 scales by 1 + 0.1 r^2, r^2 = 0.0125.
    np.testing.assert_allclose(views[1][1, 14], [500 - 50 * 1.00125, 500 + 100 * 1.00125], atol=1e-3)
    with np.load(out / "data_3d_h36m.npz", allow_pickle=True) as npz:
        positions = npz["positions_3d"].item()
    assert sorted(positions) == ["S1", "S11"] and positions["S1"]["Eating"].shape == (2, 32, 3)
    np.testing.assert_allclose(positions["S1"]["Eating"][1, KEPT[14]], [0.1, 0.2, 2.0], atol=1e-6)


def test_errors_name_file_and_expectation(source: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert exit_code(cli.main, ["h36m", "--source", str(source), "--output", str(tmp_path / "o")]) == 2  # a user mistake
    err = capsys.readouterr().err
    assert "no folder S5/MyPoseFeatures/D3_Positions" in err and "<Action>.cdf" in err
    assert not (tmp_path / "o" / "data_3d_h36m.npz").exists()
    write_pose_cdf(tmp_path / "v.cdf", pose_for(2, 0), variable="Angles")
    with pytest.raises(ValueError, match=r"v.cdf: no variable 'Pose' \(found: \['Angles'\]\)"):
        read_pose_cdf(tmp_path / "v.cdf")
    write_pose_cdf(tmp_path / "w.cdf", pose_for(2, 0)[..., :90])
    with pytest.raises(ValueError, match=r"w.cdf: variable 'Pose' has shape \(1, 2, 90\), expected \(1, N, 96\)"):
        read_pose_cdf(tmp_path / "w.cdf")
    (tmp_path / "x.cdf").write_bytes(b"not a cdf file at all")
    with pytest.raises(ValueError, match=r"x.cdf: not a readable CDF file"):
        read_pose_cdf(tmp_path / "x.cdf")


def patch_vdr_field(path: Path, offset: int, value: int) -> None:
    """Set the 4-byte big-endian field ``offset`` bytes into the 'Pose' variable record (CDF 3 VDR: +24 MaxRec,
    the last record number; +340 zNumDims; the name field starts at +84)."""
    raw = bytearray(path.read_bytes())
    vdr = raw.index(b"Pose\x00") - 84
    raw[vdr + offset:vdr + offset + 4] = value.to_bytes(4, "big", signed=True)
    path.write_bytes(bytes(raw))


@pytest.mark.parametrize("compress", [0, 6])
def test_declared_size_beyond_the_file_is_refused_before_cdflib_allocates(
        tmp_path: Path, compress: int, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    import cdflib

    path = tmp_path / "Walking.cdf"
    write_pose_cdf(path, pose_for(3, 0), compress=compress)
    np.testing.assert_allclose(read_pose_cdf(path), pose_for(3, 0).reshape(3, 32, 3) / 1000, atol=1e-6)
    patch_vdr_field(path, 24, 2_400_000 - 1)  # 2.4 M records of 3 x 96 float32 = 1,152 bytes: 2.76 GB declared
    size = path.stat().st_size
    capacity = size * (1032 if compress else 1)  # gzip inflates at most 1032-fold

    def no_read(*args, **kwargs):
        raise AssertionError("varget called: cdflib would allocate the declared size")

    monkeypatch.setattr(cdflib.CDF, "varget", no_read)
    with pytest.raises(CdfError) as err:
        read_pose_cdf(path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(f"{path}: variable 'Pose' declares 2,400,000 records of 1,152 "
                                                      "bytes (shape [3, 96], CDF_FLOAT), 2,764,800,000 bytes in all")
    assert f"more than the file can hold ({capacity:,} bytes" in message and "expected (1, N, 96)" in message
    folder = tmp_path / "src" / "S1" / "MyPoseFeatures" / "D3_Positions"  # the command: one error line, exit 2
    folder.mkdir(parents=True)
    (folder / "Walking.cdf").write_bytes(path.read_bytes())
    argv = ["h36m", "--source", str(tmp_path / "src"), "--output", str(tmp_path / "o"), "--subjects", "S1"]
    assert exit_code(cli.main, argv) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith(f"error: {folder / 'Walking.cdf'}: variable 'Pose' declares "
                                                     "2,400,000 records")


def test_damaged_dimension_count_is_refused_without_looping(tmp_path: Path) -> None:
    path = tmp_path / "Walking.cdf"
    write_pose_cdf(path, pose_for(3, 0))
    patch_vdr_field(path, 340, 2**28 + 2)  # it has 2 (N, 96); cdflib appends a size per declared dimension (minutes)
    with pytest.raises(CdfError, match=rf"{path}: not a readable CDF file \(ValueError: zVariable record at byte \d+ "
                                       r"declares 268435458 dimensions, it has room for 2\)"):
        read_pose_cdf(path)
