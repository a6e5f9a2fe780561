"""Mocap importer: BVH and ASF/AMC parsing, kinematics, resampling, and the CMU reference clips."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np
import pytest

from drpose.geometry.axes import y_up_to_z_up
from drpose.prepare import cli
from drpose.prepare.asf_amc import AsfAmcError, read_amc, read_asf
from drpose.prepare.bvh import BvhError, read_bvh
from drpose.prepare.mocap_import import load_config, map_joints, parse_units, resample, slerp

from helpers import exit_code

REPO = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("DRPOSE_SHARED", REPO.parent / "shared"))
CMU = SHARED / "data" / "cmu"
RAW = CMU / "raw"
needs_cmu = pytest.mark.skipif(not (RAW / "11_01.amc").is_file() or not (CMU / "data_3d_cmu.npz").is_file(),
                               reason=f"CMU data not found under {CMU} (set DRPOSE_SHARED)")
S = np.sqrt(0.5)


@pytest.fixture(scope="module")
def reference() -> dict:
    return np.load(CMU / "data_3d_cmu.npz", allow_pickle=True)["positions_3d"].item()


def _root_relative_mpjpe(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm((a - a[:, :1]) - (b - b[:, :1]), axis=-1).mean())


# ---------------------------------------------------------------- rotations, resampling, axes

def test_slerp_halfway_between_identity_and_quarter_turn_is_eighth_turn() -> None:
    q0 = np.array([0.0, 0.0, 0.0, 1.0])  # scalar-last, identity
    q1 = np.array([0.0, 0.0, S, S])  # 90 degrees about z
    half = slerp(q0, q1, np.array(0.5))
    np.testing.assert_allclose(half, [0, 0, np.sin(np.pi / 8), np.cos(np.pi / 8)], atol=1e-12)
    np.testing.assert_allclose(slerp(q0, -q1, np.array(0.5)), half, atol=1e-12)  # -q is the same rotation
    np.testing.assert_allclose(slerp(q0, q1, np.array(0.0)), q0, atol=1e-12)
    np.testing.assert_allclose(slerp(q0, q1, np.array(1.0)), q1, atol=1e-12)


def test_resample_120_to_50_fps_follows_constant_rotation_speed() -> None:
    frames = 121  # 1 s at 120 Hz, 1 degree per frame about z; root moving 1 unit per frame along x
    angle = np.radians(np.arange(frames))
    rot = np.zeros((frames, 1, 3, 3))
    rot[:, 0, 0, 0], rot[:, 0, 0, 1], rot[:, 0, 1, 0], rot[:, 0, 1, 1] = (
        np.cos(angle), -np.sin(angle), np.sin(angle), np.cos(angle))
    rot[:, 0, 2, 2] = 1.0
    trans = np.zeros((frames, 1, 3))
    trans[:, 0, 0] = np.arange(frames)
    out_rot, out_trans = resample(rot, trans, 120.0, 50.0)
    assert out_rot.shape == (51, 1, 3, 3)  # 0 .. 1 s at 50 fps
    expected = np.radians(2.4 * np.arange(51))  # output frame k is source frame 2.4 k
    np.testing.assert_allclose(np.arctan2(out_rot[:, 0, 1, 0], out_rot[:, 0, 0, 0]), expected, atol=1e-9)
    np.testing.assert_allclose(out_trans[:, 0, 0], 2.4 * np.arange(51), atol=1e-9)


def test_y_up_to_z_up_is_a_proper_rotation_putting_y_on_z() -> None:
    np.testing.assert_allclose(y_up_to_z_up(np.array([1.0, 2.0, 3.0])), [1.0, -3.0, 2.0])
    basis = y_up_to_z_up(np.eye(3))  # rows: images of x, y, z
    assert np.isclose(np.linalg.det(basis), 1.0)


# ---------------------------------------------------------------- ASF / AMC

ASF_TINY = """# tiny skeleton
:version 1.10
:units
  mass 1.0
  length 0.5
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name a
     direction 1 0 0
     length 2
     axis 0 0 90 XYZ
    dof rx
    limits (-180.0 180.0)
  end
  begin
     id 2
     name b
     direction 0 1 0
     length 1
     axis 0 0 0 XYZ
    dof rz
    limits (-180.0 180.0)
  end
:hierarchy
  begin
    root a
    a b
  end
"""


def test_asf_fk_local_rotation_is_c_m_c_inverse(tmp_path: Path) -> None:
    (tmp_path / "t.asf").write_text(ASF_TINY)
    (tmp_path / "t.amc").write_text(":FULLY-SPECIFIED\n:DEGREES\n1\nroot 1 2 3 0 0 0\na 0\nb 0\n"
                                    "2\nroot 1 2 3 0 0 0\na 90\nb 90\n")
    skel = read_asf(tmp_path / "t.asf")
    assert skel.mm_per_unit == pytest.approx(25.4 / 0.5)
    motion = read_amc(tmp_path / "t.amc", skel)
    pts = motion.positions(motion.local_rotations(), motion.local_translations())
    names = motion.point_names
    a_end, b_end = pts[:, names.index("a_end")], pts[:, names.index("b_end")]
    np.testing.assert_allclose(pts[:, names.index("a")], [[1, 2, 3], [1, 2, 3]], atol=1e-12)
    # Rest: a_end = root + 2 x, b_end = a_end + y.
    np.testing.assert_allclose(a_end[0], [3, 2, 3], atol=1e-12)
    np.testing.assert_allclose(b_end[0], [3, 3, 3], atol=1e-12)
    # C_a = Rz(90), so rx 90 turns about C x = y: L_a = Ry(90) sends x to -z: a_end = (1, 2, 1).
    # b: Ry(90) Rz(90) y = Ry(90) (-x) = +z: b_end = a_end + (0, 0, 1).
    np.testing.assert_allclose(a_end[1], [1, 2, 1], atol=1e-12)
    np.testing.assert_allclose(b_end[1], [1, 2, 2], atol=1e-12)
    assert pts[:, names.index("b")].tolist() == a_end.tolist()  # bones start where the parent ends


def test_asf_radians_and_fields_of_the_cmu_skeleton(tmp_path: Path) -> None:
    (tmp_path / "t.asf").write_text(ASF_TINY.replace("angle deg", "angle rad"))
    (tmp_path / "t.amc").write_text("1\nroot 0 0 0 0 0 0\na 0\nb 1.5707963267948966\n")
    skel = read_asf(tmp_path / "t.asf")
    motion = read_amc(tmp_path / "t.amc", skel)
    pts = motion.positions(motion.local_rotations(), motion.local_translations())
    np.testing.assert_allclose(pts[0, motion.point_names.index("b_end")], [1, 0, 0], atol=1e-12)  # 2x + Rz(90)y


@needs_cmu
def test_cmu_asf_fields() -> None:
    skel = read_asf(RAW / "11.asf")
    bones = {b.name: b for b in skel.bones}
    assert len(bones) == 30 and skel.mm_per_unit == pytest.approx(56.4444, abs=1e-4)
    femur = bones["lfemur"]
    assert femur.parent == "lhipjoint" and femur.dof == ("rx", "ry", "rz") and femur.axis_order == "XYZ"
    np.testing.assert_allclose(femur.axis, [0, 0, 20])
    assert femur.length == pytest.approx(7.33161)
    assert femur.limits == ((-160.0, 20.0), (-70.0, 70.0), (-60.0, 70.0))
    assert bones["head"].parent == "upperneck" and bones["lthumb"].parent == "lwrist"
    order = [b.name for b in skel.bones]
    assert all(order.index(b.parent) < order.index(b.name) for b in skel.bones if b.parent != "root")


def _amc_lines() -> list[str]:
    return (RAW / "11_01.amc").read_text().splitlines()


@needs_cmu
def test_amc_truncated_in_a_frame_names_line_and_missing_bones(tmp_path: Path) -> None:
    lines = _amc_lines()[:100]  # frame 4 starts at line 95 (4 header lines, then 30 lines per frame)
    assert lines[94] == "4"
    (tmp_path / "cut.amc").write_text("\n".join(lines) + "\n")
    with pytest.raises(AsfAmcError) as err:
        read_amc(tmp_path / "cut.amc", read_asf(RAW / "11.asf"))
    message = str(err.value)
    assert "cut.amc, line 100" in message and "frame 4 (from line 95)" in message
    assert "lthumb" in message and "truncated" in message


@needs_cmu
@pytest.mark.parametrize(
    ("line", "replacement", "expected"),
    [
        (6, "root 12.2 17.4 -40.3 -9.7 -39.9 3.9", None),  # other valid values: parses
        (7, "lowerback 12.3 abc -8.9", "line 7: bone 'lowerback': value 'abc' is not a number"),
        (7, "lowerback 12.3 1.3", "line 7: bone 'lowerback' expects 3 values, found 2"),
        (7, "spine 1 2 3", "line 7: 'spine' is not a bone with dof in 11.asf"),
        (35, "3", "line 35: expected frame number 2, found 3"),
    ],
)
def test_amc_garbled_lines(tmp_path: Path, line: int, replacement: str, expected: str | None) -> None:
    lines = _amc_lines()[:64]  # two full frames: lines 5-34 and 35-64
    lines[line - 1] = replacement
    (tmp_path / "bad.amc").write_text("\n".join(lines) + "\n")
    skel = read_asf(RAW / "11.asf")
    if expected is None:
        assert len(read_amc(tmp_path / "bad.amc", skel)) == 2
        return
    with pytest.raises(AsfAmcError, match=expected):
        read_amc(tmp_path / "bad.amc", skel)


def test_asf_errors_name_line(tmp_path: Path) -> None:
    (tmp_path / "a.asf").write_text(ASF_TINY.replace("length 2\n", "length two\n"))
    with pytest.raises(AsfAmcError, match=r"a.asf, line 17: length: expected 1 number, found 'two'"):
        read_asf(tmp_path / "a.asf")
    (tmp_path / "b.asf").write_text(ASF_TINY.replace("    a b\n", "    a c\n"))
    with pytest.raises(AsfAmcError, match=r"line 34: hierarchy names 'c', which is not a bone"):
        read_asf(tmp_path / "b.asf")
    (tmp_path / "c.asf").write_text(ASF_TINY.split(":hierarchy")[0].rsplit("  end", 1)[0])
    with pytest.raises(AsfAmcError, match=r"end of file inside the bone block from line 22 \(expected 'end'\)"):
        read_asf(tmp_path / "c.asf")


# ---------------------------------------------------------------- BVH

BVH_TINY = """HIERARCHY
ROOT r
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT c
  {
    OFFSET 0 1 0
    CHANNELS 3 Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 1 0 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.5
0 0 0 0 0 0 0 0 0
10 0 0 90 0 0 0 0 0
0 0 0 90 90 0 0 0 90
"""


def test_bvh_fk_with_listed_euler_order(tmp_path: Path) -> None:
    (tmp_path / "t.bvh").write_text(BVH_TINY)
    motion = read_bvh(tmp_path / "t.bvh")
    assert motion.fps == 2.0 and len(motion) == 3 and motion.point_names == ["r", "c", "c_end"]
    pts = motion.positions(motion.local_rotations(), motion.local_translations())
    np.testing.assert_allclose(pts[0], [[0, 0, 0], [0, 1, 0], [1, 1, 0]], atol=1e-12)
    # Root at x = 10 turned 90 about z: offset y -> -x, end x -> y.
    np.testing.assert_allclose(pts[1], [[10, 0, 0], [9, 0, 0], [9, 1, 0]], atol=1e-12)
    # Root "Zrotation Xrotation": R = Rz(90) Rx(90) sends y to z (the other order would give -x);
    # c: Rz(90) on its end offset x gives y, then the root's R sends y to z: end = (0, 0, 2).
    np.testing.assert_allclose(pts[2], [[0, 0, 0], [0, 0, 1], [0, 0, 2]], atol=1e-12)


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda t: t.replace("Frames: 3", "Frames: 5"),
         r"'Frames: 5' but only 3 frame lines \(file ends at line 21\); the file looks truncated"),
        (lambda t: t.replace("10 0 0 90", "10 0 x 90"), r"line 20: frame 1: value 'x' is not a number"),
        (lambda t: t.replace("10 0 0 90 0 0 0 0 0", "10 0 0 90"),
         r"line 20: frame 1: expected 9 values \(the channels of the HIERARCHY\), found 4"),
        (lambda t: t.split("    End Site")[0],
         r"line 9: unexpected end of file, expected JOINT, End Site or '}' in joint 'c'"),
        (lambda t: t.replace("CHANNELS 3 Y", "CHANNEL 3 Y"),
         r"line 9: expected 'CHANNELS' after the OFFSET of joint 'c', found 'CHANNEL'"),
        (lambda t: t.replace("Xrotation Zrotation", "Xrotation Wrotation"), r"line 9: joint 'c': unknown channel"),
        (lambda t: t.replace("OFFSET 0 1 0", "OFFSET 0 one 0"), r"line 8: expected a number \(OFFSET of joint 'c'\)"),
    ],
)
def test_bvh_errors_name_the_line(tmp_path: Path, edit, expected: str) -> None:
    (tmp_path / "bad.bvh").write_text(edit(BVH_TINY))
    with pytest.raises(BvhError, match=expected):
        read_bvh(tmp_path / "bad.bvh")


@needs_cmu
def test_truncated_cgspeed_bvh(tmp_path: Path) -> None:
    lines = (RAW / "01_01_cgspeed.bvh").read_text().splitlines()
    (tmp_path / "cut.bvh").write_text("\n".join(lines[:1000]) + "\n" + lines[1000][:40] + "\n")
    with pytest.raises(BvhError, match=r"cut.bvh: 'Frames: 2752' but only 814 frame lines \(file ends at line "
                                       r"1001\); the file looks truncated"):
        read_bvh(tmp_path / "cut.bvh")


@needs_cmu
def test_cgspeed_bvh_gives_rigid_bones_and_the_reference_legs(tmp_path: Path, reference: dict) -> None:
    out = tmp_path / "data_3d_bvh.npz"
    assert cli.main(["mocap", str(RAW / "01_01_cgspeed.bvh"), "--output", str(out), "--subject", "CMU01"]) == 0
    pose = np.load(out, allow_pickle=True)["positions_3d"].item()["CMU01"]["01_01_cgspeed"]
    assert pose.shape == (1147, 17, 3)  # 2752 frames at 120 Hz = 22.93 s -> 1147 frames at 50 fps
    parents = [-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 9, 8, 11, 12, 8, 14, 15]
    # The limbs. Not Hip-Spine (the lower back turns about the root, not about the hip-joint midpoint) nor
    # Thorax-Neck/Nose (lowerneck + upperneck, with the upperneck joint between): in CMU's skeleton those
    # two spans bend, in the ASF reference as well.
    limbs = [(j, p) for j, p in enumerate(parents) if p >= 0 and (j, p) not in ((7, 0), (9, 8))]
    lengths = np.stack([np.linalg.norm(pose[:, j] - pose[:, p], axis=-1) for j, p in limbs])  # (14, F)
    assert lengths.std(axis=1).max() < 1.0  # mm
    # Every segment of the BVH tree itself, after resampling to 50 fps, in mm.
    motion = read_bvh(RAW / "01_01_cgspeed.bvh")
    points = motion.positions(*resample(motion.local_rotations(), motion.local_translations(), 120.0, 50.0))
    segments = [(j, n.parent) for j, n in enumerate(motion.nodes) if n.parent >= 0]
    seg = np.stack([np.linalg.norm(points[:, j] - points[:, p], axis=-1) for j, p in segments]) * 56.444
    assert seg.std(axis=1).max() < 1.0
    # The same take as the reference's ASF/AMC "Jump 01_01"; the cgspeed skeleton differs in the upper body
    # (no thorax or wrist segment), the hips, legs and spine must agree.
    ref = reference["CMU01"]["Jump 01_01"]
    n = min(len(ref), len(pose))
    assert _root_relative_mpjpe(pose[:n, :8], ref[:n, :8]) < 10.0


# ---------------------------------------------------------------- the CMU reference clips

@needs_cmu
@pytest.mark.parametrize(
    ("subject", "action", "asf", "amc", "frames"),
    [
        # 597 frames at 120 Hz = 4.967 s -> 249 frames at 50 fps (frame k is source frame 2.4 k).
        ("CMU11", "Kick 11_01", "11.asf", "11_01.amc", 249),
        # 358 frames at 120 Hz -> 149 frames. The reference's metadata gives this clip's source as the
        # 120 Hz AMC (only 35_02 and later came from 30 Hz copies), so the times match at 120 Hz.
        ("CMU35", "Walk 35_01", "35.asf", "35_01.amc", 149),
    ],
)
def test_asf_amc_import_matches_reference(tmp_path: Path, reference: dict, subject: str, action: str,
                                          asf: str, amc: str, frames: int) -> None:
    out = tmp_path / "data_3d_mine.npz"
    argv = ["mocap", str(RAW / asf), str(RAW / amc), "--output", str(out), "--subject", subject, "--action", action]
    assert cli.main(argv) == 0
    with np.load(out, allow_pickle=True) as npz:
        pose = npz["positions_3d"].item()[subject][action]
        meta = json.loads(str(npz["metadata"]))
    assert pose.shape == (frames, 17, 3) and pose.dtype == np.float32
    assert _root_relative_mpjpe(pose, reference[subject][action]) < 10.0
    assert meta["units"] == "mm" and meta["up_axis"] == "z" and meta["fps"] == 50.0
    clip = meta["clips"][subject][action]
    assert [s["file"] for s in clip["sources"]] == [asf, amc] and clip["source_fps"] == 120.0
    assert not list(tmp_path.glob("*.tmp"))  # atomic write leaves no temporary file


@needs_cmu
def test_append_adds_a_subject(tmp_path: Path) -> None:
    out = tmp_path / "data_3d_two.npz"
    assert cli.main(["mocap", str(RAW / "11.asf"), str(RAW / "11_01.amc"), "--output", str(out), "--fps", "25"]) == 0
    assert cli.main(["mocap", str(RAW / "35.asf"), str(RAW / "35_01.amc"), "--output", str(out), "--fps", "25",
                     "--append"]) == 0
    with np.load(out, allow_pickle=True) as npz:
        positions, meta = npz["positions_3d"].item(), json.loads(str(npz["metadata"]))
    assert {s: list(a) for s, a in positions.items()} == {"11": ["11_01"], "35": ["35_01"]}
    assert len(positions["11"]["11_01"]) == 125 and set(meta["clips"]) == {"11", "35"}  # 4.967 s at 25 fps


# ---------------------------------------------------------------- config and command-line errors

def _write_config(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "map.yaml"
    path.write_text(text)
    return path


def test_config_errors_are_specific(tmp_path: Path) -> None:
    base = (REPO / "conf" / "mocap" / "cmu_asf.yaml").read_text()
    with pytest.raises(ValueError, match=r"map.yaml: 'joints' must name exactly .* missing \['Head'\]"):
        load_config(_write_config(tmp_path, base.replace("  Head: [head_end]\n", "")))
    with pytest.raises(ValueError, match=r"map.yaml: key 'up_axis' must be 'y' or 'z', found 'x'"):
        load_config(_write_config(tmp_path, base.replace("up_axis: y", "up_axis: x")))
    names = sorted({n for joint in load_config(REPO / "conf" / "mocap" / "cmu_asf.yaml").joints for n in joint})
    config = load_config(_write_config(tmp_path, base.replace("[head_end]", "[head_ends]")))
    with pytest.raises(ValueError, match=r"joints.Head uses \['head_ends'\], not points of this skeleton"):
        map_joints(np.zeros((1, len(names), 3)), names, config)


def test_cli_rejects_amc_without_asf(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "x.amc").write_text("1\n")
    assert exit_code(cli.main, ["mocap", str(tmp_path / "x.amc"), "--output", str(tmp_path / "o.npz")]) == 2  # a user mistake: exit code 2
    assert "expected .bvh files, or one .asf plus .amc files" in capsys.readouterr().err
    assert not (tmp_path / "o.npz").exists()


def test_mapping_averages_points() -> None:
    config = load_config(REPO / "conf" / "mocap" / "cmu_asf.yaml")
    names = sorted({n for joint in config.joints for n in joint})
    points = np.arange(len(names) * 3, dtype=float).reshape(1, -1, 3)
    joints = map_joints(points, names, config)
    left, right = points[0, names.index("lfemur")], points[0, names.index("rfemur")]
    np.testing.assert_allclose(joints[0, 0], (left + right) / 2)
    np.testing.assert_allclose(joints[0, 10], points[0, names.index("head_end")])


def test_amc_motion_without_frames_is_rejected(tmp_path: Path) -> None:
    (tmp_path / "t.asf").write_text(ASF_TINY)
    (tmp_path / "t.amc").write_text(":FULLY-SPECIFIED\n:DEGREES\n")
    with pytest.raises(AsfAmcError, match=r"t.amc, line 2: no frames"):
        read_amc(tmp_path / "t.amc", read_asf(tmp_path / "t.asf"))


def test_cli_bvh_with_own_config_units_and_source_rate(tmp_path: Path) -> None:
    (tmp_path / "t.bvh").write_text(BVH_TINY)
    joints = "\n".join(f"  {name}: [{'c_end' if name == 'Head' else 'r, c' if name == 'Spine' else 'r'}]"
                       for name in ("Hip", "RHip", "RKnee", "RFoot", "LHip", "LKnee", "LFoot", "Spine", "Thorax",
                                    "Neck/Nose", "Head", "LShoulder", "LElbow", "LWrist", "RShoulder", "RElbow",
                                    "RWrist"))
    config = _write_config(tmp_path, f"format: bvh\nup_axis: y\njoints:\n{joints}\n")
    out = tmp_path / "data_3d_tiny.npz"
    argv = ["mocap", str(tmp_path / "t.bvh"), "--config", str(config), "--units", "m", "--fps", "0",
            "--subject", "T", "--action", "tiny", "--output", str(out)]
    assert cli.main(argv) == 0
    with np.load(out, allow_pickle=True) as npz:
        pose = npz["positions_3d"].item()["T"]["tiny"]
        meta = json.loads(str(npz["metadata"]))
    assert pose.shape == (3, 17, 3) and meta["fps"] is None and meta["clips"]["T"]["tiny"]["source_fps"] == 2.0
    # Frame 0, y up in metres: Head = c_end = (1, 1, 0) m -> (1000, 0, 1000) mm z up; Spine = (r + c) / 2.
    np.testing.assert_allclose(pose[0, 10], [1000.0, 0.0, 1000.0], atol=1e-3)
    np.testing.assert_allclose(pose[0, 7], [0.0, 0.0, 500.0], atol=1e-3)
    # Frame 2: c_end = (0, 0, 2) m, y up -> (0, -2000, 0) mm z up.
    np.testing.assert_allclose(pose[2, 10], [0.0, -2000.0, 0.0], atol=1e-3)


@pytest.mark.parametrize(("text", "mm"), [("mm", 1.0), ("cm", 10.0), ("m", 1000.0), ("in", 25.4), ("56.5", 56.5)])
def test_units_option(text: str, mm: float) -> None:
    assert parse_units(text) == mm


def test_units_option_rejects_unknown() -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=r"expected one of \['cm', 'in', 'inch', 'm', 'mm'\]"):
        parse_units("furlong")
    with pytest.raises(argparse.ArgumentTypeError, match="mm per unit must be positive, found -1.0"):
        parse_units("-1")
