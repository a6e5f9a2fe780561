# python predict.py input=<photo | video | folder of images | keypoints .json|.npy|.npz> ckpt_path=<refiner.ckpt>
#   [sampler.H=..] [output=..]   (photos and videos need `make install-detector`; docs/keypoints.md)
defaults:
  - _self_
  - sampler: default
  - paths: default
  - hydra: default

task_name: predict
# torch threads: auto = the free cores (drpose.threads; OMP_NUM_THREADS wins) or a number
threads: auto
ckpt_path: ???
input: ???
# Written into the run folder unless an absolute path is given.
output: prediction.npz
layout: auto          # keypoint files: auto | coco17 | h36m17 | blazepose33 (see docs/keypoints.md)
width: null           # keypoint files: image size in pixels, when the file does not say
height: null
# Photos and videos: one person per frame, the largest found, followed through a video (docs/keypoints.md,
# "Which person"). To choose among several, give a pixel box [x0, y0, x1, y1] around them: the search
# only looks inside it (a video's person is then followed wherever they go).
person_box: null
# What the lifter sees: `person` = a virtual crop around a person smaller than any of its training people
# (below 0.27 of the width, their 5th percentile), `image` = always the whole image (docs/keypoints.md, "Small people").
framing: person
detector:
  python: null        # the detector environment's python; null = .venv-detector/bin/python (make install-detector)
overlay: true         # photos and videos: the frame with its 2D keypoints beside the 3D pose (PNG / MP4)
# Pinhole intrinsics in pixels when known (else the file's, else a Human3.6M-like default: f = 1.15 w,
# centre = image centre). Only used to place the root for the aggregate (JPMA) reduction.
focal_length: null    # [fx, fy]
center: null          # [cx, cy]
conf_threshold: 0.3   # joints below this confidence are filled from neighbouring frames
max_missing_share: 0.5
# No future frame anywhere (missing joints held, trailing framing median, causal smoother only): null = as the
# checkpoint (true for a causal temporal predictor), true | false (a temporal checkpoint must agree; docs/keypoints.md)
causal: null
# none | val: also pose_3d_smoothed, the checkpoint's validation-chosen smoother (eval.smooth=fit; docs/temporal.md)
smooth: none
reduction: aggregate  # aggregate (JPMA with the estimated root) | average
device: cpu
batch_size: 256       # frames per model pass
progress: true        # progress bars over frames (detector, lifting, overlay)
figure: true          # a Figure-5-style plot of the middle valid frame
animate: false        # a GIF of the refined sequence
bvh: false            # also prediction.bvh + prediction_held.txt: an animation for Blender & co (docs/animation.md)
fps: 25               # GIF and BVH frame rate when the input has none (a video's own rate is used otherwise)
