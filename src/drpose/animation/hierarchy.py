"""The BVH skeleton drpose writes (docs/animation.md): the 17 Human3.6M joints plus zero-offset helpers.

A BVH joint's rotation turns all of its children together, so a joint with several children that must turn
apart (Hip: the two hips and the spine; Thorax: the neck and the two shoulders) gets one zero-offset helper
joint per child, as CMU's own BVH files do (``LHipJoint``, ``LowerBack``). The helper's rotation aims that
child's bone. Every joint's rest orientation is the world's (identity), so a joint's OFFSET is its bone's
rest direction times the sequence's bone length.

Rest pose, in the BVH world frame (Y up, the person facing +Z, their left on +X): legs and arms hang
down (-Y), the spine, neck and head point up (+Y), the hip and collarbone bones point sideways (+-X).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drpose.geometry.skeleton import NUM_JOINTS, PARENTS

# The names the BVH gives the 17 Human3.6M joints, in drpose's joint order (drpose.geometry.skeleton).
H36M_BVH_NAMES = ("Hip", "RHip", "RKnee", "RFoot", "LHip", "LKnee", "LFoot", "Spine", "Thorax",
                  "Neck", "Head", "LShoulder", "LElbow", "LWrist", "RShoulder", "RElbow", "RWrist")
# Zero-offset helper joints: the H36M joint whose bone (from its parent) each one aims.
HELPERS = {1: "RHipJoint", 4: "LHipJoint", 7: "LowerBack", 9: "LowerNeck", 11: "LClavicle", 14: "RClavicle"}
_X, _Y = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
# Unit rest direction of the bone from each joint's parent to the joint (world frame, see above).
REST_DIRECTIONS = {1: -_X, 2: -_Y, 3: -_Y, 4: _X, 5: -_Y, 6: -_Y, 7: _Y, 8: _Y, 9: _Y, 10: _Y,
                   11: _X, 12: -_Y, 13: -_Y, 14: -_X, 15: -_Y, 16: -_Y}
# End sites (display only: no predicted joint lies there) continue their joint's bone by this share of it.
END_SITE_SHARE = 0.25
# One Euler order for every joint, three distinct axes: R = Ry(a1) @ Rz(a2) @ Rx(a3), intrinsic. With the
# limbs hanging down at rest, the middle axis (Z) reaches 90 degrees only when a limb is raised sideways
# to the horizontal or the body lies on its side (the gimbal-lock pose of this order).
EULER_ORDER = "YZX"


@dataclass(frozen=True)
class BvhJoint:
    """A joint of the written file: ``h36m`` its Human3.6M index (None for a helper), ``aims`` the H36M joint
    whose bone (from its parent) this joint's rotation points, None where it aims none."""

    name: str
    parent: int  # index into JOINTS, -1 for the root
    h36m: int | None
    aims: int | None


def _children(j: int) -> list[int]:
    return [c for c in range(NUM_JOINTS) if PARENTS[c] == j]


def _build() -> tuple[BvhJoint, ...]:
    """Depth-first, parents first: each H36M joint below a helper when its parent has several children."""
    joints: list[BvhJoint] = []

    def add(j: int, parent: int) -> None:
        kids = _children(j)
        aims = kids[0] if len(kids) == 1 else None
        index = len(joints)
        joints.append(BvhJoint(H36M_BVH_NAMES[j], parent, j, aims))
        for c in kids:
            if len(kids) > 1:
                helper = len(joints)
                joints.append(BvhJoint(HELPERS[c], index, None, c))
                add(c, helper)
            else:
                add(c, index)

    add(0, -1)
    return tuple(joints)


JOINTS = _build()
JOINT_INDEX = {j.name: i for i, j in enumerate(JOINTS)}
# The BVH joint of each Human3.6M joint, in drpose's joint order.
H36M_TO_BVH = tuple(next(i for i, j in enumerate(JOINTS) if j.h36m == k) for k in range(NUM_JOINTS))


def offsets(bone_lengths: np.ndarray) -> np.ndarray:
    """(len(JOINTS), 3) OFFSETs from (17,) bone lengths (index = the child joint; entry 0 unused):
    zero for the root and the helpers, length x rest direction for the H36M joints."""
    out = np.zeros((len(JOINTS), 3))
    for i, joint in enumerate(JOINTS):
        if joint.h36m is not None and joint.h36m > 0:
            out[i] = bone_lengths[joint.h36m] * REST_DIRECTIONS[joint.h36m]
    return out


def end_sites(bone_lengths: np.ndarray) -> dict[int, np.ndarray]:
    """The End Site OFFSET of every joint without children (JOINTS index -> (3,))."""
    parents = {j.parent for j in JOINTS}
    return {i: END_SITE_SHARE * bone_lengths[j.h36m] * REST_DIRECTIONS[j.h36m]
            for i, j in enumerate(JOINTS) if i not in parents}
