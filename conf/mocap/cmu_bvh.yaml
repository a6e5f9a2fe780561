# Joint mapping: the CMU skeleton in cgspeed's BVH conversion -> Human3.6M 17 joints.
# Point names are BVH joint names (the joint's position) or "<joint>_end" (its End Site). A list is averaged.
# The BVH tree follows the ASF bones: a BVH joint sits where the ASF bone of the same place starts
# (LeftUpLeg = lfemur, LeftLeg = ltibia, Spine = upperback, Head = head, LeftArm = lhumerus, ...),
# except that the conversion drops the ASF thorax and wrist segments: Neck and the shoulders start at
# Spine1 (top of upperback) and LeftHand is the end of the forearm (radius), so Thorax and the wrists
# sit a few centimetres from the ASF mapping's points.
format: bvh
unit_mm: 56.444444   # cgspeed keeps CMU's length unit: 1/0.45 inch
up_axis: y
joints:
  Hip: [LeftUpLeg, RightUpLeg]
  RHip: [RightUpLeg]
  RKnee: [RightLeg]
  RFoot: [RightFoot]
  LHip: [LeftUpLeg]
  LKnee: [LeftLeg]
  LFoot: [LeftFoot]
  Spine: [Spine]
  Thorax: [Neck]
  Neck/Nose: [Head]
  Head: [Head_end]
  LShoulder: [LeftArm]
  LElbow: [LeftForeArm]
  LWrist: [LeftHand]
  RShoulder: [RightArm]
  RElbow: [RightForeArm]
  RWrist: [RightHand]
