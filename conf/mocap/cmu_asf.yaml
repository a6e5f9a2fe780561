# Joint mapping: CMU ASF/AMC skeleton -> Human3.6M 17 joints (the table in data/cmu/README.md).
# Point names: "<bone>" is the START of that ASF bone, "<bone>_end" its end, "root" the root.
# A list is averaged. Used by `drpose-prepare mocap <x>.asf <x_yy>.amc ...`.
format: asf_amc
source_fps: 120    # AMC files do not store their rate; the CMU database was captured at 120 Hz
up_axis: y         # CMU frames are y-up; the output is z-up via (x, y, z) -> (x, -z, y)
joints:
  Hip: [lfemur, rfemur]      # midpoint of the hip-joint centres
  RHip: [rfemur]
  RKnee: [rtibia]
  RFoot: [rfoot]
  LHip: [lfemur]
  LKnee: [ltibia]
  LFoot: [lfoot]
  Spine: [upperback]         # top of lowerback
  Thorax: [lowerneck]        # top of thorax, where the clavicles start
  Neck/Nose: [head]          # top of upperneck (CMU has no nose: the skull base)
  Head: [head_end]
  LShoulder: [lhumerus]
  LElbow: [lradius]
  LWrist: [lhand]
  RShoulder: [rhumerus]
  RElbow: [rradius]
  RWrist: [rhand]
