# @package _global_
# The CMU benchmark recipe (experiment=cmu) with the temporal predictor (docs/temporal.md): everything as
# experiment=cmu except predictor=tcn over a window of data.window frames (27: filter_widths [3, 3, 3]), the
# refiner conditioned on the same window's 2D (refiner.window) and no training augmentation.
#   python train.py experiment=cmu_temporal data.keypoints=detector
#   python train.py experiment=cmu_temporal data.causal=true                   # no future frame
#   python train.py experiment=cmu_temporal data.window=81 predictor.filter_widths=[3,3,3,3]
# Not yet timed or tuned: the epochs are experiment=cmu's; choose any change on the validation person only.
# Unaugmented (augment=none, experiment=cmu's round-3 form): the augmentation replaces one frame's 2D, not a
# window's, so it has no temporal counterpart yet.
defaults:
  - cmu
  - override /predictor: tcn
  - override /augment: none

task_name: cmu_temporal
data:
  window: 27
refiner:
  window: ${data.window}   # the SGCT's 2D condition: the window's frames (refiner.window=1: the centre frame only)
