"""Users' 2D keypoints: COCO-17 -> H36M-17, file formats, missing-joint filling, normalisation."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

from drpose.inference import (
    COCO17_NAMES,
    coco17_to_h36m17,
    fill_missing,
    load_keypoints,
    normalize_for_model,
)

# A hand-built person facing the camera (pixels); their left side is on the image's right.
COCO_PERSON = {
    "nose": (100, 140), "left_eye": (106, 130), "right_eye": (94, 130), "left_ear": (112, 134),
    "right_ear": (88, 134), "left_shoulder": (130, 200), "right_shoulder": (70, 200),
    "left_elbow": (140, 250), "right_elbow": (60, 250), "left_wrist": (145, 300), "right_wrist": (55, 300),
    "left_hip": (120, 300), "right_hip": (80, 300), "left_knee": (118, 400), "right_knee": (82, 400),
    "left_ankle": (116, 500), "right_ankle": (84, 500),
}
# The same person in H36M-17 order, derived by hand (docs/keypoints.md).
H36M_EXPECTED = np.array([
    (100, 300),  # Hip: midpoint of the hips
    (80, 300), (82, 400), (84, 500),  # right leg
    (120, 300), (118, 400), (116, 500),  # left leg
    (100, 250),  # Spine: midpoint of Hip (100, 300) and Thorax (100, 200)
    (100, 200),  # Thorax: midpoint of the shoulders
    (100, 140),  # Neck/Nose: the nose
    (100, 95),  # Head: eyes (100, 130) + 0.5 * ((100, 130) - (100, 200))
    (130, 200), (140, 250), (145, 300),  # left arm
    (70, 200), (60, 250), (55, 300),  # right arm
], dtype=np.float64)
COCO_CONF = 0.5 + 0.01 * np.arange(17)  # distinct per COCO joint: conf of COCO joint i is 0.5 + i / 100


def coco_xy(shift: float = 0.0) -> np.ndarray:
    return np.array([COCO_PERSON[name] for name in COCO17_NAMES], dtype=np.float64) + shift  # (17, 2)


def coco_flat(shift: float = 0.0, third: np.ndarray = COCO_CONF) -> list[float]:
    return np.concatenate([coco_xy(shift), np.asarray(third, dtype=np.float64)[:, None]], axis=1).ravel().tolist()


# ----------------------------------------------------------------------------- COCO-17 -> H36M-17


def test_coco_mapping_on_hand_built_skeleton() -> None:
    xy, conf = coco17_to_h36m17(coco_xy()[None])
    np.testing.assert_allclose(xy[0], H36M_EXPECTED, atol=1e-12)
    np.testing.assert_array_equal(conf, np.ones((1, 17)))


def test_coco_mapping_commutes_with_image_similarity() -> None:
    kp = coco_xy()[None]
    moved, _ = coco17_to_h36m17(kp * 2.5 + np.array([30.0, -7.0]))  # scale the image, then shift it
    np.testing.assert_allclose(moved[0], H36M_EXPECTED * 2.5 + np.array([30.0, -7.0]), atol=1e-9)


def test_coco_mapping_confidence_is_min_of_sources() -> None:
    _, conf = coco17_to_h36m17(coco_xy()[None], COCO_CONF[None])
    c = dict(zip(COCO17_NAMES, COCO_CONF))
    assert conf[0, 0] == pytest.approx(min(c["left_hip"], c["right_hip"]))  # Hip
    assert conf[0, 1] == pytest.approx(c["right_hip"])  # RHip taken directly
    assert conf[0, 7] == pytest.approx(min(c["left_hip"], c["right_hip"], c["left_shoulder"], c["right_shoulder"]))
    assert conf[0, 8] == pytest.approx(min(c["left_shoulder"], c["right_shoulder"]))  # Thorax
    assert conf[0, 9] == pytest.approx(c["nose"])
    assert conf[0, 10] == pytest.approx(min(c["left_eye"], c["right_eye"], c["left_shoulder"], c["right_shoulder"]))
    assert conf[0, 16] == pytest.approx(c["right_wrist"])


def test_coco_mapping_nan_source_stays_local() -> None:
    kp = coco_xy()[None].copy()
    conf = np.ones((1, 17))
    kp[0, COCO17_NAMES.index("left_eye")] = np.nan
    conf[0, COCO17_NAMES.index("left_eye")] = np.nan
    xy, out_conf = coco17_to_h36m17(kp, conf)
    assert np.isnan(xy[0, 10]).all() and np.isnan(out_conf[0, 10])  # only Head uses the eyes
    others = [j for j in range(17) if j != 10]
    np.testing.assert_allclose(xy[0, others], H36M_EXPECTED[others])
    np.testing.assert_array_equal(out_conf[0, others], 1.0)


def test_coco_mapping_rejects_wrong_shape() -> None:
    with pytest.raises(ValueError, match=r"\(N, 17, 2\), found \(2, 18, 2\)"):
        coco17_to_h36m17(np.zeros((2, 18, 2)))


# ----------------------------------------------------------------------------- file formats


def write_json(tmp_path, obj, name="kp.json"):
    path = tmp_path / name
    path.write_text(json.dumps(obj))
    return path


def test_json_records_pick_best_person_and_sort_frames(tmp_path) -> None:
    records = [
        {"image_id": 1, "keypoints": coco_flat(shift=10.0), "score": 0.8},
        {"image_id": 0, "keypoints": coco_flat(shift=1000.0), "score": 0.4},  # a weaker second person
        {"image_id": 0, "keypoints": coco_flat(), "score": 0.9},
    ]
    kp = load_keypoints(write_json(tmp_path, records), width=1000, height=800)
    assert kp.frame_ids == [0, 1] and kp.source_layout == "coco17"
    assert (kp.width, kp.height) == (1000, 800)
    np.testing.assert_allclose(kp.xy[0], H36M_EXPECTED)
    np.testing.assert_allclose(kp.xy[1], H36M_EXPECTED + 10.0)
    assert kp.conf[0, 0] == pytest.approx(min(COCO_CONF[11], COCO_CONF[12]))
    assert kp.intrinsics is None


def test_json_records_without_frame_key_are_one_per_frame(tmp_path) -> None:
    records = [{"keypoints": coco_flat(shift=s)} for s in (0.0, 5.0, 7.0)]
    kp = load_keypoints(write_json(tmp_path, records), width=300, height=600)
    assert kp.frame_ids == [0, 1, 2]
    np.testing.assert_allclose(kp.xy[:, 8], [[100, 200], [105, 205], [107, 207]])  # Thorax


def test_json_coco_dict_with_images_and_visibility_flags(tmp_path) -> None:
    flags = np.full(17, 2.0)
    flags[COCO17_NAMES.index("left_wrist")] = 0  # unlabelled: COCO writes x = y = 0
    flags[COCO17_NAMES.index("right_knee")] = 1  # labelled but occluded
    flat = np.asarray(coco_flat(third=flags)).reshape(17, 3)
    flat[COCO17_NAMES.index("left_wrist"), :2] = 0.0
    data = {
        "images": [{"id": 7, "width": 640, "height": 480}, {"id": 8, "width": 640, "height": 480},
                   {"id": 9, "width": 640, "height": 480}],
        "annotations": [{"image_id": 7, "keypoints": flat.ravel().tolist()},
                        {"image_id": 9, "keypoints": coco_flat(shift=2.0, third=np.full(17, 2))}],
        "categories": [{"id": 1, "name": "person"}],
    }
    kp = load_keypoints(write_json(tmp_path, data))
    assert (kp.width, kp.height) == (640, 480) and kp.frame_ids == [7, 8, 9]
    assert kp.conf[0, 13] == 0.0  # LWrist unlabelled
    assert kp.conf[0, 2] == 1.0  # RKnee occluded but labelled
    assert kp.conf[0, 0] == 1.0
    np.testing.assert_array_equal(kp.conf[1], 0.0)  # image 8 has no person
    np.testing.assert_array_equal(kp.xy[1], 0.0)
    np.testing.assert_allclose(kp.xy[2], H36M_EXPECTED + 2.0)


def test_json_dict_with_arrays_layout_and_intrinsics(tmp_path) -> None:
    pts = np.concatenate([H36M_EXPECTED, np.full((17, 1), 0.7)], axis=1)[None].repeat(2, axis=0)  # (2, 17, 3)
    data = {"width": 640, "height": 480, "layout": "h36m17", "keypoints": pts.tolist(), "frame_ids": ["a", "b"],
            "intrinsics": {"focal_length": 1000.0, "center": [480.0, 120.0]}}
    kp = load_keypoints(write_json(tmp_path, data))
    np.testing.assert_allclose(kp.xy, pts[..., :2])
    np.testing.assert_allclose(kp.conf, 0.7)
    assert kp.frame_ids == ["a", "b"] and kp.source_layout == "h36m17"
    assert kp.intrinsics.focal_length == (1000.0, 1000.0)
    # f * 2 / w = 1000 * 2 / 640; c: 480 / 640 * 2 - 1 = 0.5, 120 / 640 * 2 - 480 / 640 = -0.375
    np.testing.assert_allclose(kp.intrinsics.camera_vector(640, 480), [3.125, 3.125, 0.5, -0.375, 0, 0, 0, 0, 0])


def test_npy_with_arguments(tmp_path) -> None:
    arr = H36M_EXPECTED[None].repeat(3, axis=0)  # (3, 17, 2)
    np.save(tmp_path / "kp.npy", arr)
    kp = load_keypoints(tmp_path / "kp.npy", layout="h36m17", width=1000, height=1000)
    np.testing.assert_allclose(kp.xy, arr)
    np.testing.assert_array_equal(kp.conf, 1.0)
    assert kp.frame_ids == [0, 1, 2]


def test_npz_with_metadata_converts_coco(tmp_path) -> None:
    pts = np.concatenate([coco_xy(), COCO_CONF[:, None]], axis=1)[None].repeat(2, axis=0)  # (2, 17, 3)
    np.savez(tmp_path / "kp.npz", keypoints=pts, width=1280, height=720, layout="coco17",
             frame_ids=np.array([10, 11]), focal_length=np.array([900.0, 910.0]), center=np.array([640.0, 360.0]))
    kp = load_keypoints(tmp_path / "kp.npz")
    np.testing.assert_allclose(kp.xy[1], H36M_EXPECTED)
    assert kp.conf[1, 9] == pytest.approx(COCO_CONF[0])
    assert (kp.width, kp.height, kp.frame_ids) == (1280, 720, [10, 11])
    assert kp.intrinsics.focal_length == (900.0, 910.0)


def test_npz_single_unnamed_array(tmp_path) -> None:
    np.savez(tmp_path / "kp.npz", H36M_EXPECTED[None])
    kp = load_keypoints(tmp_path / "kp.npz", layout="h36m17", width=200, height=600)
    np.testing.assert_allclose(kp.xy[0], H36M_EXPECTED)


def test_nan_allowed_only_for_missing_joints(tmp_path) -> None:
    pts = np.concatenate([H36M_EXPECTED, np.ones((17, 1))], axis=1)[None].repeat(2, axis=0)
    pts[1, 5, :2] = np.nan
    pts[1, 5, 2] = 0.0  # marked missing: accepted, stored as xy 0, conf 0
    np.save(tmp_path / "ok.npy", pts)
    kp = load_keypoints(tmp_path / "ok.npy", layout="h36m17", width=10, height=10)
    assert kp.conf[1, 5] == 0.0 and not np.isnan(kp.xy).any()
    pts[1, 5, 2] = 0.9
    np.save(tmp_path / "bad.npy", pts)
    with pytest.raises(ValueError, match=r"bad\.npy.*frame 1, joint 5 \(LKnee\).*nan.*confidence 0\.9"):
        load_keypoints(tmp_path / "bad.npy", layout="h36m17", width=10, height=10)


# ----------------------------------------------------------------------------- errors


def test_error_ambiguous_layout_for_bare_array(tmp_path) -> None:
    np.save(tmp_path / "kp.npy", np.zeros((2, 17, 2)))
    with pytest.raises(ValueError, match=r"kp\.npy: cannot tell the joint layout.*layout='coco17'"):
        load_keypoints(tmp_path / "kp.npy", width=10, height=10)


def test_error_wrong_joint_count(tmp_path) -> None:
    np.save(tmp_path / "kp.npy", np.zeros((4, 18, 2)))
    with pytest.raises(ValueError, match=r"shape \(4, 18, 2\); expected \(N, 17, 2\) or \(N, 17, 3\)"):
        load_keypoints(tmp_path / "kp.npy", layout="coco17", width=10, height=10)


def test_error_unknown_layout_names(tmp_path) -> None:
    np.save(tmp_path / "kp.npy", np.zeros((1, 17, 2)))
    with pytest.raises(ValueError, match=r"unknown layout 'openpose'; expected one of \('auto', 'coco17', 'h36m17', 'blazepose33'\)"):
        load_keypoints(tmp_path / "kp.npy", layout="openpose")
    path = write_json(tmp_path, {"width": 9, "height": 9, "layout": "body25", "keypoints": [H36M_EXPECTED.tolist()]})
    with pytest.raises(ValueError, match=r"unknown 'layout' entry 'body25'"):
        load_keypoints(path)


def test_error_layout_conflict(tmp_path) -> None:
    np.savez(tmp_path / "kp.npz", keypoints=np.zeros((1, 17, 2)), layout="h36m17")
    with pytest.raises(ValueError, match=r"declares layout 'h36m17' but layout='coco17'"):
        load_keypoints(tmp_path / "kp.npz", layout="coco17", width=10, height=10)


def test_error_missing_and_conflicting_size(tmp_path) -> None:
    path = write_json(tmp_path, [{"image_id": 0, "keypoints": coco_flat()}])
    with pytest.raises(ValueError, match=r"kp\.json: image width is unknown.*width= argument"):
        load_keypoints(path, height=480)
    path = write_json(tmp_path, {"width": 1000, "height": 1000, "keypoints": [coco_flat()]}, "sized.json")
    with pytest.raises(ValueError, match=r"conflicting image widths: 1000 \(from the file\), 640 \(from the width"):
        load_keypoints(path, width=640)
    with pytest.raises(ValueError, match=r"height from the height argument must be a positive integer, found -5"):
        load_keypoints(path, height=-5)


def test_error_bad_record(tmp_path) -> None:
    path = write_json(tmp_path, [{"image_id": 0, "keypoints": coco_flat()[:50]}])
    with pytest.raises(ValueError, match=r"record 0: 'keypoints' must be a flat list of 51 values.*found 50 values"):
        load_keypoints(path, width=10, height=10)
    path = write_json(tmp_path, {"images": [{"id": 1}], "annotations": [{"image_id": 2, "keypoints": coco_flat()}]})
    with pytest.raises(ValueError, match=r"image ids \[2\] not in 'images'"):
        load_keypoints(path, width=10, height=10)
    path = write_json(tmp_path, {"images": [{"id": 1}, {"id": 1}], "annotations": [{"image_id": 1,
                                                                                   "keypoints": coco_flat()}]})
    with pytest.raises(ValueError, match=r"'images' ids must be unique integers or strings, found repeated ids"):
        load_keypoints(path, width=10, height=10)


def test_error_npz_contents(tmp_path) -> None:
    np.savez(tmp_path / "kp.npz", keypoints=np.zeros((1, 17, 2)), widht=10)
    with pytest.raises(ValueError, match=r"has arrays \['keypoints', 'widht'\]; expected 'keypoints'"):
        load_keypoints(tmp_path / "kp.npz", layout="h36m17", width=10, height=10)
    np.save(tmp_path / "obj.npy", np.array([{"keypoints": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match=r"obj\.npy holds pickled Python objects"):
        load_keypoints(tmp_path / "obj.npy")
    (tmp_path / "kp.pkl").write_bytes(pickle.dumps([1]))
    with pytest.raises(ValueError, match=r"unsupported extension '\.pkl'"):
        load_keypoints(tmp_path / "kp.pkl")


# ----------------------------------------------------------------------------- missing joints


def sequence(n: int) -> np.ndarray:
    """(n, 17, 2) with joint j at frame t = (10 t + j, -3 t + 2 j): linear in time, known values."""
    t = np.arange(n, dtype=np.float64)[:, None]
    j = np.arange(17, dtype=np.float64)[None, :]
    return np.stack([10 * t + j, -3 * t + 2 * j], axis=-1)


def test_fill_interpolates_midpoint() -> None:
    kp = sequence(3)
    kp[1, 5] = (999.0, 999.0)  # a bad detection, flagged by its confidence
    conf = np.ones((3, 17))
    conf[1, 5] = 0.1
    out = fill_missing(kp, conf)
    np.testing.assert_allclose(out.xy[1, 5], (kp[0, 5] + kp[2, 5]) / 2)  # (15, 7)
    np.testing.assert_allclose(out.xy[1, 5], (15.0, 7.0))
    assert out.missing.sum() == 1 and out.missing[1, 5]
    assert out.valid.all()


def test_fill_edges_hold_nearest_valid_and_nan_is_missing() -> None:
    kp = sequence(4)
    conf = np.ones((4, 17))
    conf[0, 3] = np.nan
    conf[1, 3] = 0.0
    conf[3, 3] = 0.29  # below the default threshold 0.3
    conf[2, 4] = 0.3  # exactly at the threshold: kept
    out = fill_missing(kp, conf)
    np.testing.assert_allclose(out.xy[[0, 1, 3], 3], kp[[2, 2, 2], 3])
    assert not out.missing[2, 4]
    np.testing.assert_allclose(out.xy[:, 4], kp[:, 4])


def test_fill_uses_times() -> None:
    kp = sequence(3)
    kp[2] = kp[1] + 30.0  # frame 2 is three time units after frame 1 at the same speed
    conf = np.ones((3, 17))
    conf[1, 0] = 0.0
    out = fill_missing(kp, conf, times=np.array([0.0, 1.0, 4.0]))
    np.testing.assert_allclose(out.xy[1, 0], kp[0, 0] + (kp[2, 0] - kp[0, 0]) / 4)


def test_fill_flags_frames_with_too_many_missing_joints() -> None:
    conf = np.ones((4, 17))
    conf[0, :8] = 0.0  # 8 / 17 = 47% missing: still valid
    conf[2, :9] = 0.0  # 9 / 17 = 53% missing: invalid, but still filled
    out = fill_missing(sequence(4), conf)
    np.testing.assert_array_equal(out.valid, [True, True, False, True])
    np.testing.assert_allclose(out.xy[2], sequence(4)[2])  # between full frames 1 and 3, linear data: exact
    assert not fill_missing(sequence(4), conf, max_missing_share=0.4).valid[0]


def test_fill_joint_missing_everywhere_invalidates_all_frames() -> None:
    conf = np.ones((2, 17))
    conf[:, 10] = 0.0
    out = fill_missing(sequence(2), conf)
    assert not out.valid.any()
    assert out.missing[:, 10].all()


def test_fill_errors() -> None:
    with pytest.raises(ValueError, match=r"conf must have shape \(2, 17\), found \(2, 16\)"):
        fill_missing(sequence(2), np.ones((2, 16)))
    with pytest.raises(ValueError, match="strictly increasing"):
        fill_missing(sequence(2), np.ones((2, 17)), times=np.array([1.0, 1.0]))


# ----------------------------------------------------------------------------- normalisation


def test_normalize_for_model() -> None:
    kp = np.zeros((1, 17, 2))
    kp[0, 0] = (500, 500)  # image centre of a 1000 x 1000 image -> (0, 0)
    kp[0, 1] = (1000, 0)  # top-right corner -> (1, -1)
    out = normalize_for_model(kp, 1000, 1000)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out[0, :2], [[0, 0], [1, -1]])
    wide = normalize_for_model(np.full((17, 2), (0.0, 250.0)), 1000, 500)  # X / w * 2 - [1, h / w]
    np.testing.assert_allclose(wide[0], (-1.0, 0.0))
    with pytest.raises(ValueError, match=r"expected shape \(\.\.\., 17, 2\), found \(17, 3\)"):
        normalize_for_model(np.zeros((17, 3)), 10, 10)
    with pytest.raises(ValueError, match="height must be a positive number, found 0"):
        normalize_for_model(np.zeros((17, 2)), 10, 0)


# ----------------------------------------------------------------------------- BlazePose-33 keypoint files

# MediaPipe Pose's landmark index of each COCO-17 point, written out from MediaPipe's documentation (pose
# landmark model: 0 nose, 2 left eye, 5 right eye, 7/8 ears, 11/12 shoulders, 13/14 elbows, 15/16 wrists,
# 23/24 hips, 25/26 knees, 27/28 ankles), not taken from drpose.
BLAZEPOSE_INDEX = {
    "nose": 0, "left_eye": 2, "right_eye": 5, "left_ear": 7, "right_ear": 8, "left_shoulder": 11,
    "right_shoulder": 12, "left_elbow": 13, "right_elbow": 14, "left_wrist": 15, "right_wrist": 16,
    "left_hip": 23, "right_hip": 24, "left_knee": 25, "right_knee": 26, "left_ankle": 27, "right_ankle": 28,
}


def blazepose_person() -> np.ndarray:
    """(33, 3) x, y, visibility: the COCO person at MediaPipe's indices, the other 16 landmarks far off."""
    lm = np.zeros((33, 3))
    lm[:, :2] = (900.0, 900.0)  # eye corners, mouth, hands, heels, toes: must not reach any H36M joint
    lm[:, 2] = 0.99
    for i, name in enumerate(COCO17_NAMES):
        lm[BLAZEPOSE_INDEX[name], :2] = COCO_PERSON[name]
        lm[BLAZEPOSE_INDEX[name], 2] = COCO_CONF[i]
    return lm


def test_blazepose33_file_maps_to_the_hand_derived_h36m_pose(tmp_path) -> None:
    path = tmp_path / "blazepose.npz"
    np.savez(path, keypoints=np.stack([blazepose_person()] * 2), width=1000, height=1000)  # no layout entry
    kp = load_keypoints(path)  # 33 joints: BlazePose-33 without being told
    assert kp.source_layout == "blazepose33" and kp.xy.shape == (2, 17, 2)
    np.testing.assert_allclose(kp.xy[1], H36M_EXPECTED, atol=1e-12)
    c = dict(zip(COCO17_NAMES, COCO_CONF))  # visibility as confidence, min over a derived joint's sources
    assert kp.conf[0, 3] == pytest.approx(c["right_ankle"])  # RFoot: the ankle, not the heel or toe
    assert kp.conf[0, 8] == pytest.approx(min(c["left_shoulder"], c["right_shoulder"]))  # Thorax
    assert kp.conf[0, 10] == pytest.approx(min(c["left_eye"], c["right_eye"], c["left_shoulder"], c["right_shoulder"]))
    json_path = tmp_path / "blazepose.json"  # the keypoint-dict JSON with a layout entry, same result
    json_path.write_text(json.dumps({"width": 1000, "height": 1000, "layout": "blazepose33",
                                     "keypoints": [blazepose_person().tolist()]}))
    np.testing.assert_allclose(load_keypoints(json_path).xy[0], H36M_EXPECTED, atol=1e-12)


def test_blazepose33_file_mistakes(tmp_path) -> None:
    person = blazepose_person()
    seventeen = tmp_path / "seventeen.npz"
    np.savez(seventeen, keypoints=np.zeros((1, 17, 3)), width=640, height=480)
    with pytest.raises(ValueError, match=r"17 joints per frame, but layout 'blazepose33' has 33"):
        load_keypoints(seventeen, layout="blazepose33")
    thirty_three = tmp_path / "thirty_three.npz"
    np.savez(thirty_three, keypoints=person[None], layout="coco17", width=1000, height=1000)
    with pytest.raises(ValueError, match=r"33 joints per frame, but layout 'coco17' has 17.*blazepose33"):
        load_keypoints(thirty_three)
    normalised = tmp_path / "normalised.npz"  # MediaPipe's landmark.x / .y: fractions of the image
    np.savez(normalised, keypoints=np.concatenate([person[:, :2] / 1000.0, person[:, 2:]], axis=1)[None],
             width=1000, height=1000)
    with pytest.raises(ValueError, match=r"normalised landmarks; store pixels \(x \* width, y \* height\)"):
        load_keypoints(normalised)
    missing_hip = person.copy()
    missing_hip[23] = (np.nan, np.nan, 0.0)  # left hip not found: Hip, LHip and Spine are missing
    path = tmp_path / "missing.npz"
    np.savez(path, keypoints=missing_hip[None], width=1000, height=1000)
    kp = load_keypoints(path)
    assert np.flatnonzero(kp.conf[0] == 0).tolist() == [0, 4, 7]


# ----------------------------------------------------------------------------- detector frames, framing


def test_fill_absent_frames_keeps_the_detectors_own_hidden_joints() -> None:
    from drpose.inference.missing import fill_absent_frames

    kp = np.stack([H36M_EXPECTED, np.full((17, 2), np.nan), H36M_EXPECTED + 10.0])  # frame 1: nobody found
    conf = np.full((3, 17), 0.9)
    conf[1] = 0.0
    conf[0, 5] = 0.1  # a hidden left knee: BlazePose still placed it
    out = fill_absent_frames(kp, conf, present=np.array([True, False, True]), threshold=0.3)
    np.testing.assert_allclose(out.xy[0], H36M_EXPECTED)  # kept, not interpolated from frame 2
    np.testing.assert_allclose(out.xy[1], H36M_EXPECTED + 5.0)  # halfway between its neighbours
    assert out.missing[0].tolist() == [j == 5 for j in range(17)] and out.missing[1].all()
    assert out.valid.tolist() == [True, False, True]


def test_framing_crops_around_a_small_person() -> None:
    from drpose.inference.framing import person_framing

    person = np.zeros((17, 2))
    person[:, 0] = np.linspace(300, 320, 17)
    person[:, 1] = np.linspace(200, 270, 17)  # 70 px tall in a 700 x 500 image: 0.10 of the width
    fr = person_framing(person[None], np.array([[700, 500]]))
    # enlarged until they span the training range's lower end 0.27: width 70 / 0.27, height with the image's
    # aspect ratio, centred on the box centre (310, 235); zoom 0.27 / 0.10
    w = 70 / 0.27
    np.testing.assert_allclose(fr.size[0], (w, w * 500 / 700))
    np.testing.assert_allclose(fr.origin[0], (310 - w / 2, 235 - w / 2 * 500 / 700))
    assert fr.zoom[0] == pytest.approx(2.7)
    probe = np.zeros((1, 17, 2))
    probe[0, 0], probe[0, 1], probe[0, 2] = (310, 235), (310 + w / 2, 235), (310 - w / 2, 235 - w / 2 * 500 / 700)
    x = fr.to_model(probe)[0]
    np.testing.assert_allclose(x[:3], [(0, 0), (1, 0), (-1, -500 / 700)], atol=1e-6)  # centre, right edge, corner


def test_framing_leaves_a_person_inside_the_training_range() -> None:
    """A person below the training median (0.354) but above its 5th percentile (0.27) is the lifter's own
    kind of input: no crop (cropping them cost accuracy on the CMU test people, issue 24 item 5)."""
    from drpose.inference.framing import person_framing

    person = np.zeros((2, 17, 2))
    person[:, :, 0] = np.linspace(300, 320, 17)
    person[0, :, 1] = np.linspace(100, 100 + 0.30 * 700, 17)  # spans 0.30 of a 700 px width
    person[1, :, 1] = np.linspace(100, 100 + 0.26 * 700, 17)  # 0.26: just below the range, a crop of zoom 0.27/0.26
    fr = person_framing(person, np.array([[700, 500], [700, 500]]))
    np.testing.assert_array_equal(fr.origin[0], [0, 0])
    np.testing.assert_array_equal(fr.size[0], [700, 500])
    assert fr.zoom[1] == pytest.approx(0.27 / 0.26)
    # a small zoom enlarges the person where they stand: the box centre keeps its normalised position
    box_centre = (person[1].min(axis=0) + person[1].max(axis=0)) / 2
    np.testing.assert_allclose(fr.to_model(box_centre[None, None].repeat(2, 0))[1, 0],
                               (box_centre[0] / 700 * 2 - 1, box_centre[1] / 700 * 2 - 500 / 700), atol=1e-6)


def test_framing_centres_a_person_far_smaller_than_the_training_range() -> None:
    """From 2.5x on the crop is centred on the person; between 1.5x and 2.5x the box centre moves linearly
    from its own normalised position to the crop's centre (2x: half way)."""
    from drpose.inference.framing import person_framing

    person = np.zeros((17, 2))
    person[:, 0] = 100.0 + np.linspace(0, 10, 17)
    person[:, 1] = 120.0 + np.linspace(0, 0.135 * 700, 17)  # spans 0.135 of the width: zoom 2
    fr = person_framing(person[None], np.array([[700, 500]]))
    assert fr.zoom[0] == pytest.approx(2.0)
    c = (person.min(axis=0) + person.max(axis=0)) / 2
    own = (c[0] / 700 * 2 - 1, c[1] / 700 * 2 - 500 / 700)  # its place in the whole image, normalised
    np.testing.assert_allclose(fr.to_model(c[None, None])[0, 0], np.array(own) / 2, atol=1e-6)


def test_framing_keeps_the_whole_image_for_a_large_person() -> None:
    from drpose.inference.framing import person_framing, whole_images

    kp = H36M_EXPECTED[None] * [1.0, 1.0]  # 90 x 405 px: 0.63 of a 640 px width, inside the training range
    fr = person_framing(kp, np.array([[640, 480]]))
    np.testing.assert_array_equal(fr.origin, [[0, 0]])
    np.testing.assert_array_equal(fr.size, [[640, 480]])
    np.testing.assert_allclose(fr.to_model(kp), normalize_for_model(kp, 640, 480), atol=1e-6)
    np.testing.assert_allclose(whole_images(np.array([[640, 480]])).to_model(kp), normalize_for_model(kp, 640, 480),
                               atol=1e-6)


def test_framing_is_only_a_crop_the_root_stays_that_of_the_real_camera() -> None:
    import torch

    from drpose.inference import Intrinsics
    from drpose.inference.framing import person_framing, whole_images
    from drpose.inference.root import estimate_root

    rng = np.random.default_rng(3)
    rel = rng.uniform(-0.4, 0.4, (17, 3))
    rel[:, 1] *= 2.5  # a tall body
    rel -= rel[0]
    t = np.array([1.5, 0.4, 18.0])  # 18 m away: about 70 px tall in this camera
    f, c, size = 805.0, np.array([350.0, 250.0]), np.array([[700, 500]])
    cam = rel + t
    px = f * cam[:, :2] / cam[:, 2:3] + c  # pinhole projection (pixels)
    intr = Intrinsics((f, f), (float(c[0]), float(c[1])))
    crop = person_framing(px[None], size)
    assert crop.zoom[0] > 2  # the person is small: a real crop
    for fr in (whole_images(size), crop):
        x = torch.as_tensor(fr.to_model(px[None]), dtype=torch.float64)
        camera = torch.as_tensor(fr.camera_vector(0, intr)[None], dtype=torch.float64)
        root = estimate_root(torch.as_tensor(rel[None]), x, camera)[0].numpy()
        np.testing.assert_allclose(root, t, rtol=1e-5)


def test_running_median_of_the_person_size() -> None:
    from drpose.inference.framing import running_median

    np.testing.assert_allclose(running_median(np.array([1.0, 100.0, 3.0, 4.0, 5.0]), 3), [50.5, 3, 4, 4, 4.5])
    np.testing.assert_array_equal(running_median(np.array([1.0, 100.0]), 1), [1.0, 100.0])
