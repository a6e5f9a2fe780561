# The training augmentation (drpose.data.augment_rows, docs/method.md#augmentation): each training row is
# replaced by an augmented copy with probability p, in both stages; validation and test rows never are.
# Every part is a switch with its magnitude; the options (none, all) include this with
# `defaults: [_base, _self_]`. Not an option by itself.
p: 0.0
stages: [predictor, refiner]   # the training stages whose rows are augmented ([refiner]: the predictor trains on the data as it is)
bone_length:          # body shape: every bone group scaled per clip, left/right alike, joint angles kept
  enabled: false
  range: 0.2          # scale ~ U[1 - range, 1 + range] per group (hip, thigh, shin, spine, ..., forearm)
bone_direction:       # new poses: bone directions in the parent's frame perturbed, the subtree following
  enabled: false
  std: 0.2            # Gaussian on each axis of the unit direction
  percentiles: [1.0, 99.0]   # kept within this range of the training split's directions (per bone, per axis)
body_halves:          # new poses: the legs of another training row, joined at the pelvis, hip lines yaw-aligned
  enabled: false
yaw:                  # view: a rotation about the world's vertical through the root, seen by the row's camera
  enabled: false
  max_deg: 180.0      # ~ U[-max, max]
tilt:                 # view: a tilt about a horizontal axis through the root
  enabled: false
  max_deg: 10.0
distance:             # the person's size in the image: the root's distance from the camera times U[lo, hi]
  enabled: false
  range: [0.8, 1.5]
detector_errors:      # with a detector-like 2D input (its file's metadata.noise): fresh errors of that model
  enabled: true
  spread: 1.0         # times the model's per-joint sigma (1.5 with frame_correlation 0.5: a mismatched detector)
  frame_correlation: null    # null = the model's; single-frame rows see only the per-frame law
stage_parts:          # per stage, the enabled parts it keeps (null: all of them); e.g. augment.stage_parts.predictor=[distance,tilt]
  predictor: null
  refiner: null
