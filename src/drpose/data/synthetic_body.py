"""The synthetic people's body model: Human3.6M-like bone lengths, joint-angle limits and the forward
kinematics of the Human3.6M-17 skeleton driven by joint angles.

Body frame of the angle model: x forward, y left, z up. Positive angles: flexion moves a thigh or an
upper arm forwards, a knee bends its shin backwards, an elbow bends its forearm forwards, abduction
moves a limb outwards, pelvis pitch and spine bend lean the body forwards.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from drpose.geometry.skeleton import NUM_JOINTS

# Mean Human3.6M-like bone lengths in metres, by child joint (parent in skeleton.PARENTS).
BONE_LENGTHS_M = {
    1: 0.133, 2: 0.445, 3: 0.445,  # Hip-RHip, RHip-RKnee, RKnee-RFoot
    4: 0.133, 5: 0.445, 6: 0.445,  # left leg
    7: 0.233, 8: 0.257, 9: 0.121, 10: 0.115,  # Spine, Thorax, Neck/Nose, Head
    11: 0.151, 12: 0.278, 13: 0.251,  # LShoulder, LElbow, LWrist
    14: 0.151, 15: 0.278, 16: 0.251,  # right arm
}
MIRROR_BONE = {1: 4, 2: 5, 3: 6, 14: 11, 15: 12, 16: 13}  # right bone -> left bone (same length)

# Joint-angle limits in degrees; every generated angle is clipped to them.
JOINT_LIMITS_DEG = {
    "pelvis_pitch": (-15.0, 70.0), "pelvis_roll": (-15.0, 15.0),
    "hip_flex": (-30.0, 125.0), "hip_abd": (-15.0, 45.0), "knee": (0.0, 150.0),
    "spine_bend": (-25.0, 60.0), "spine_lat": (-30.0, 30.0), "spine_twist": (-45.0, 45.0),
    "head_pitch": (-40.0, 50.0), "head_yaw": (-70.0, 70.0),
    "shoulder_flex": (-50.0, 180.0), "shoulder_abd": (-10.0, 160.0), "shoulder_rot": (-60.0, 90.0),
    "elbow": (0.0, 150.0),
}
SIDED = ("hip_flex", "hip_abd", "knee", "shoulder_flex", "shoulder_abd", "shoulder_rot", "elbow")
ANGLE_NAMES = tuple(
    [a for a in JOINT_LIMITS_DEG if a not in SIDED] + [f"{a}_{s}" for a in SIDED for s in ("l", "r")]
)
ANKLE_HEIGHT_M = 0.08  # ankle joint above the floor when the foot is on it
_NECK_TILT = np.deg2rad(25.0)  # Neck/Nose sits forwards of the thorax-up axis
_HEAD_TILT = np.deg2rad(-10.0)  # the head top slightly behind the nose
_SHOULDER_DROP = 0.1  # shoulders slightly below the thorax


def _rot(axis: int, deg: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) about world axis 0 (x), 1 (y) or 2 (z) by ``deg`` degrees."""
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i], out[..., i, j], out[..., j, i], out[..., j, j] = c, -s, s, c
    return out


def _apply(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate one vector (3,) by rotations (N, 3, 3) -> (N, 3)."""
    return r @ np.asarray(v, dtype=np.float64)


def _rx(deg: np.ndarray) -> np.ndarray:
    """Rotations (N, 3, 3) about x."""
    return _rot(0, deg)


def _ry(deg: np.ndarray) -> np.ndarray:
    """Rotations (N, 3, 3) about y."""
    return _rot(1, deg)


def _rz(deg: np.ndarray) -> np.ndarray:
    """Rotations (N, 3, 3) about z."""
    return _rot(2, deg)


def _unit_xz(tilt: float) -> np.ndarray:
    """Unit vector tilted forwards from the up axis by ``tilt`` radians."""
    return np.array([np.sin(tilt), 0.0, np.cos(tilt)])


def forward_kinematics(
    angles: Mapping[str, np.ndarray], heading_deg: np.ndarray, bones: Mapping[int, float]
) -> np.ndarray:
    """Joint positions (N, 17, 3) relative to the root, world-aligned, from angle curves in degrees."""
    pos = np.zeros(heading_deg.shape + (NUM_JOINTS, 3))
    pelvis = _rz(heading_deg) @ _ry(angles["pelvis_pitch"]) @ _rx(angles["pelvis_roll"])  # (N, 3, 3)
    down, up = np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0])
    for side, (hip, knee, foot), lateral in (("r", (1, 2, 3), -1.0), ("l", (4, 5, 6), 1.0)):
        pos[:, hip] = _apply(pelvis, [0.0, lateral * bones[hip], 0.0])
        thigh = pelvis @ _rx(lateral * angles[f"hip_abd_{side}"]) @ _ry(-angles[f"hip_flex_{side}"])
        pos[:, knee] = pos[:, hip] + _apply(thigh, bones[knee] * down)
        shin = thigh @ _ry(angles[f"knee_{side}"])  # knee flexion swings the shin backwards
        pos[:, foot] = pos[:, knee] + _apply(shin, bones[foot] * down)
    half = {k: angles[k] / 2 for k in ("spine_twist", "spine_bend", "spine_lat")}
    segment = _rz(half["spine_twist"]) @ _ry(half["spine_bend"]) @ _rx(half["spine_lat"])  # half per segment
    lower = pelvis @ segment
    pos[:, 7] = _apply(lower, bones[7] * up)
    chest = lower @ segment
    pos[:, 8] = pos[:, 7] + _apply(chest, bones[8] * up)
    head = chest @ _rz(angles["head_yaw"]) @ _ry(angles["head_pitch"])
    pos[:, 9] = pos[:, 8] + _apply(head, bones[9] * _unit_xz(_NECK_TILT))
    pos[:, 10] = pos[:, 9] + _apply(head, bones[10] * _unit_xz(_HEAD_TILT))
    for side, (sho, elb, wri), lateral in (("l", (11, 12, 13), 1.0), ("r", (14, 15, 16), -1.0)):
        clavicle = np.array([0.0, lateral, -_SHOULDER_DROP]) / np.hypot(1.0, _SHOULDER_DROP)
        pos[:, sho] = pos[:, 8] + _apply(chest, bones[sho] * clavicle)
        upper = (
            chest @ _rx(lateral * angles[f"shoulder_abd_{side}"]) @ _ry(-angles[f"shoulder_flex_{side}"])
            @ _rz(lateral * angles[f"shoulder_rot_{side}"])
        )
        pos[:, elb] = pos[:, sho] + _apply(upper, bones[elb] * down)
        fore = upper @ _ry(-angles[f"elbow_{side}"])  # elbow flexion swings the forearm forwards
        pos[:, wri] = pos[:, elb] + _apply(fore, bones[wri] * down)
    return pos


def clip_to_limits(angles: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Every angle curve clipped to its range in :data:`JOINT_LIMITS_DEG` (sided names end in _l/_r)."""
    out = {}
    for name, curve in angles.items():
        base = name[:-2] if name[-2:] in ("_l", "_r") else name
        lo, hi = JOINT_LIMITS_DEG[base]
        out[name] = np.clip(curve, lo, hi)
    return out
