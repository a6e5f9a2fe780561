"""Pose transforms of the training augmentation (docs/method.md#augmentation), on world-frame poses
(B, 17, 3) in metres, z up: bone lengths, bone directions in their parent's frame, body halves, yaw and
tilt about the root, and the vertical placement that keeps the lowest joint's height.

Bone directions in the parent's frame: the pelvis frame ``P`` has the columns a = unit(LHip - RHip),
u = the spine direction made orthogonal to a, f = a x u. The joints next to the root (the hips and the
spine) share ``P``; every other joint's frame is its parent's frame turned by the smallest rotation that
takes the chain's reference axis (-u for the legs, +u for the spine, head and arms) onto the bone into
the joint (a rotation-minimising frame along the kinematic chain). A bone's direction in its parent's
frame is then the parent's frame transposed times the unit bone vector, and forward kinematics from
``P`` and these local directions rebuilds the pose exactly (:func:`assemble_local`).
"""

from __future__ import annotations

import numpy as np

from drpose.geometry.skeleton import BONES, NUM_JOINTS, PARENTS

ROOT = 0
# Bone groups scaled alike (left and right share one scale): name -> child joints of its bones.
BONE_GROUPS: dict[str, tuple[int, ...]] = {
    "hip": (1, 4), "thigh": (2, 5), "shin": (3, 6), "spine": (7,), "thorax": (8,), "neck": (9,),
    "head": (10,), "shoulder": (11, 14), "upper_arm": (12, 15), "forearm": (13, 16),
}
# The legs below the pelvis (the body half taken from a donor) and the joints next to the root, whose bones
# define the pelvis frame (never turned by the direction perturbation).
LOWER_BODY = (1, 2, 3, 4, 5, 6)
PELVIS_CHILDREN = tuple(j for j, p in enumerate(PARENTS) if p == ROOT)
PERTURBED_JOINTS = tuple(j for j, p in enumerate(PARENTS) if p > ROOT)
LEG_JOINTS = (2, 3, 5, 6)
UP = np.array([0.0, 0.0, 1.0])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def bone_vectors(pose: np.ndarray) -> np.ndarray:
    """Child minus parent of every joint (B, 17, 3); the root's row is zero."""
    parents = np.array([max(p, 0) for p in PARENTS])
    return pose - pose[:, parents]


def assemble(root: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Pose from the root (B, 3) and bone vectors (B, 17, 3), parent before child along the chain."""
    pose = np.empty_like(vectors)
    pose[:, ROOT] = root
    for j, p in BONES:  # PARENTS lists every parent before its children
        pose[:, j] = pose[:, p] + vectors[:, j]
    return pose


def group_scale_per_joint(group_scale: np.ndarray) -> np.ndarray:
    """Per-joint bone scale (B, 17) from per-group scales (B, len(BONE_GROUPS)); the root's is 1."""
    scale = np.ones((len(group_scale), NUM_JOINTS))
    for g, joints in enumerate(BONE_GROUPS.values()):
        scale[:, list(joints)] = group_scale[:, [g]]
    return scale


def scale_bones(pose: np.ndarray, group_scale: np.ndarray) -> np.ndarray:
    """Every bone's length times its group's scale (B, G), directions kept (so every joint angle stays)."""
    vectors = bone_vectors(pose) * group_scale_per_joint(group_scale)[..., None]
    return assemble(pose[:, ROOT], vectors)


def pelvis_frame(pose: np.ndarray) -> np.ndarray:
    """(B, 3, 3) with columns a (hip line, right to left), u (spine, orthogonal to a), f = a x u."""
    a = _unit(pose[:, 4] - pose[:, 1])
    spine = pose[:, 7] - pose[:, ROOT]
    u = _unit(spine - np.sum(spine * a, axis=-1, keepdims=True) * a)
    return np.stack([a, u, np.cross(a, u)], axis=-1)


def _swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation (B, 3, 3) taking unit vectors a onto b (Rodrigues; b = -a is clamped)."""
    v = np.cross(a, b)  # (B, 3)
    c = np.sum(a * b, axis=-1)[:, None, None]
    k = np.zeros(v.shape[:-1] + (3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return np.eye(3) + k + k @ k / np.maximum(1.0 + c, 1e-6)


def _reference_axis(j: int) -> np.ndarray:
    """The chain's reference axis in local coordinates: -u for the legs, +u elsewhere."""
    return np.array([0.0, -1.0, 0.0]) if j in LEG_JOINTS else np.array([0.0, 1.0, 0.0])


def _next_frame(frames: np.ndarray, j: int, p: int, direction: np.ndarray) -> np.ndarray:
    """Frame of joint j from its parent's frame and the unit bone direction into j (B, 3)."""
    if p == ROOT:
        return frames[:, ROOT]
    ref = frames[:, p] @ _reference_axis(j)  # (B, 3) the reference axis in world coordinates
    return _swing(ref, direction) @ frames[:, p]


def local_directions(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pelvis frame (B, 3, 3), unit bone directions in the parent's frame (B, 17, 3), bone lengths (B, 17))."""
    vectors = bone_vectors(pose)
    lengths = np.linalg.norm(vectors, axis=-1)  # (B, 17)
    directions = _unit(vectors)
    frames = np.empty((len(pose), NUM_JOINTS, 3, 3))
    frames[:, ROOT] = pelvis_frame(pose)
    local = np.zeros_like(vectors)
    for j, p in BONES:
        local[:, j] = np.einsum("bki,bk->bi", frames[:, p], directions[:, j])  # R_p^T d_j
        frames[:, j] = _next_frame(frames, j, p, directions[:, j])
    return frames[:, ROOT], local, lengths


def assemble_local(root: np.ndarray, pelvis: np.ndarray, local: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Forward kinematics: the pose (B, 17, 3) from the root, the pelvis frame and :func:`local_directions`."""
    frames = np.empty((len(root), NUM_JOINTS, 3, 3))
    frames[:, ROOT] = pelvis
    vectors = np.zeros(local.shape)
    for j, p in BONES:
        d = np.einsum("bik,bk->bi", frames[:, p], _unit(local[:, j]))  # R_p l_j
        vectors[:, j] = lengths[:, j, None] * d
        frames[:, j] = _next_frame(frames, j, p, d)
    return assemble(root, vectors)


def direction_range(poses: np.ndarray, percentiles: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Per bone and axis, the low and high percentile (17, 3) of the local directions of ``poses``."""
    _, local, _ = local_directions(poses)
    lo, hi = np.percentile(local, percentiles, axis=0)
    return lo, hi


def perturb_directions(pose: np.ndarray, noise: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Local directions of the bones below the pelvis plus ``noise`` (B, 17, 3), each axis kept within
    [low, high] (17, 3) (widened to hold the original direction), renormalised; the subtree follows."""
    pelvis, local, lengths = local_directions(pose)
    moved = local.copy()
    joints = list(PERTURBED_JOINTS)
    lo, hi = np.minimum(low[joints], local[:, joints]), np.maximum(high[joints], local[:, joints])
    moved[:, joints] = _unit(np.clip(local[:, joints] + noise[:, joints], lo, hi))
    return assemble_local(pose[:, ROOT], pelvis, moved, lengths)


def rotate_about_root(pose: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Rotations (B, 3, 3) applied about each pose's root."""
    root = pose[:, ROOT : ROOT + 1]
    return root + np.einsum("bij,bkj->bki", rotation, pose - root)


def yaw_matrix(angle: np.ndarray) -> np.ndarray:
    """Rotations (B, 3, 3) by ``angle`` (B,) radians about the world's vertical (z) axis."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((len(angle), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1], out[:, 2, 2] = c, -s, s, c, 1.0
    return out


def tilt_matrix(axis_angle: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (B, 3, 3) by ``angle`` about the horizontal axis at heading ``axis_angle`` (both (B,) radians)."""
    axis = np.stack([np.cos(axis_angle), np.sin(axis_angle), np.zeros_like(angle)], axis=-1)  # (B, 3)
    k = np.zeros((len(angle), 3, 3))
    k[:, 0, 2], k[:, 1, 2] = axis[:, 1], -axis[:, 0]
    k[:, 2, 0], k[:, 2, 1] = -axis[:, 1], axis[:, 0]
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * k @ k


def heading(pose: np.ndarray) -> np.ndarray:
    """Heading (B,) radians of the hip line (RHip -> LHip) projected on the floor."""
    a = pose[:, 4] - pose[:, 1]
    return np.arctan2(a[:, 1], a[:, 0])


def exchange_halves(recipient: np.ndarray, donor: np.ndarray) -> np.ndarray:
    """The donor's legs (hips, knees, feet) on the recipient's trunk, head and arms: joined at the
    recipient's pelvis in the world frame, the donor's hip line turned about the vertical onto the recipient's."""
    turn = yaw_matrix(heading(recipient) - heading(donor))
    legs = np.einsum("bij,bkj->bki", turn, donor[:, LOWER_BODY] - donor[:, ROOT : ROOT + 1])
    out = recipient.copy()
    out[:, LOWER_BODY] = recipient[:, ROOT : ROOT + 1] + legs
    return out


def keep_lowest_height(pose: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``pose`` moved vertically so that its lowest joint is as high as ``reference``'s (both (B, 17, 3))."""
    shift = reference[..., 2].min(axis=-1) - pose[..., 2].min(axis=-1)  # (B,)
    return pose + shift[:, None, None] * UP
