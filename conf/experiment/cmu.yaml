# @package _global_
# The real-motion benchmark (docs/results.md): CMU mocap, DC-GCT + SGCT, selected on a validation
# person held out of training (CMU49, drpose.protocols.CMU_VAL_SUBJECTS: unseen person and motion, as the
# test subjects are); protocol = data.keypoints (detector | gt), one model each:
#   python train.py experiment=cmu data.keypoints=detector
# Every 4th training frame (as the reference run of the public code), full-rate test set. 19 + 8 epochs
# (~29 min on 2 CPU cores, within the public code's ~36 min; docs/results.md, "Time"); the epoch of each
# stage is selected on the validation person. The refiner's 8: with 19, its validation MPJPE on the held-out
# person was lowest at epoch 4 / 3 / 4 (seeds 1-3) and never lower later, and no schedule or seed depends on
# max_epochs, so epochs 1-8 and the kept checkpoint are those of a 19-epoch run; the 11 epochs saved keep
# `make reproduce-cmu` (two protocols and Table 5) under 90 min. (Until round 3 validation was every 6th
# clip of all training subjects: data.val_subjects=[] data.train_subjects=<all five>.)
# Round 4: the refiner trains on augmented rows (augment=all, stage 2 only), the predictor on the data as it
# is: chosen on the validation person over augment=none and augment=all in both stages (docs/results.md,
# "Round 4: how the recipe is chosen"); augment=none refiner=sgct_prm gives round 3's recipe. The refiner is SGCT without the
# PRM, by the same rule within this augmentation (validation mean of 3 seeds 132.8 against 133.1 mm with the
# PRM: level, the rule decides; docs/results.md, "Round 4 headline"); refiner=sgct_prm gives the paper's.
defaults:
  - override /data: cmu
  - override /predictor: dcgct
  - override /refiner: sgct
  - override /sampler: single
  - override /augment: all

task_name: cmu
augment:
  stages: [refiner]
data:
  train_subjects: ${drpose_protocol:cmu_fit_subjects}
  val_subjects: ${drpose_protocol:cmu_val_subjects}
  stride: 4
  test_stride: 1
stages:
  predictor:
    max_epochs: 19
  refiner:
    max_epochs: 8
eval:
  figures: 6
# The spread's calibration for the multi-hypothesis evals (H=10, K=1 and K=10), fitted on validation
# after stage 2 (docs/uncertainty.md); the model selection itself stays at H=1, K=1.
calibration:
  H: 10
  K: [1, 10]
  limit: 1000
