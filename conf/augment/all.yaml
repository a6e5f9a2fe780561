# Every part on (docs/method.md#augmentation): half of the training rows replaced by augmented copies.
#   python train.py experiment=cmu augment=all
# A mismatched detector (errors of another spread and correlation than the benchmark's):
#   augment=all augment.detector_errors.spread=1.5 augment.detector_errors.frame_correlation=0.5
defaults:
  - _base
  - _self_

p: 0.5
bone_length: {enabled: true}
bone_direction: {enabled: true}
body_halves: {enabled: true}
yaw: {enabled: true}
tilt: {enabled: true}
distance: {enabled: true}
