# @package _global_
# The real-motion benchmark (docs/results.md): CMU mocap, DC-GCT + SGCT + PRM, selected on the
# validation clips of the training subjects; protocol = data.keypoints (detector | gt), one model each:
#   python train.py experiment=cmu data.keypoints=detector
# Every 4th training frame (as the reference run of the public code), full-rate test set.
defaults:
  - override /data: cmu
  - override /predictor: dcgct
  - override /refiner: sgct_prm
  - override /sampler: single

task_name: cmu
data:
  stride: 4
  test_stride: 1
stages:
  predictor:
    max_epochs: 6
  refiner:
    max_epochs: 6
eval:
  figures: 6
