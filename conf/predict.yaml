# python predict.py input=<keypoints .json|.npy|.npz> ckpt_path=<refiner.ckpt> [sampler.H=..] [output=..]
defaults:
  - _self_
  - sampler: default
  - paths: default
  - hydra: default

task_name: predict
ckpt_path: ???
input: ???
# Written into the run folder unless an absolute path is given.
output: prediction.npz
layout: auto          # auto | coco17 | h36m17 (see docs/keypoints.md)
width: null           # image size in pixels, when the file does not say
height: null
# Pinhole intrinsics in pixels when known (else the file's, else a Human3.6M-like default: f = 1.15 w,
# centre = image centre). Only used to place the root for the aggregate (JPMA) reduction.
focal_length: null    # [fx, fy]
center: null          # [cx, cy]
conf_threshold: 0.3   # joints below this confidence are filled from neighbouring frames
max_missing_share: 0.5
reduction: aggregate  # aggregate (JPMA with the estimated root) | average
device: cpu
figure: true          # a Figure-5-style plot of the middle valid frame
animate: false        # a GIF of the refined sequence
fps: 25
