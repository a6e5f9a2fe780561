# Your own 3D-only motion capture (drpose.data.mocap): a positions_3d .npz such as the output of
# `drpose-prepare mocap`, seen by the four Human3.6M cameras, 2D by projection (+ detector-like errors).
# The derived files are cached in ${paths.cache_dir}/mocap-<hash>/ (hash of the source file and of every
# setting below that changes them). Usage: python train.py data=mocap data.path=/data/data_3d_mine.npz
#   data.train_subjects=[..] data.test_subjects=[..]
defaults:
  - _base
  - noise_config: detector     # drpose.data.detector_noise.DetectorNoiseConfig's defaults (pixels)
  - _self_

_target_: drpose.data.mocap.MocapDataModule
path: ???                              # the mocap .npz: {subject: {action: (frames, 17, 3)}}
cache_dir: ${paths.cache_dir}
camera_file: ${paths.h36m_cameras}
units: mm                              # the source file's units: m | cm | mm
up_axis: z                             # the source file's up axis: z | y (y up: (x, y, z) -> (x, -z, y))
camera_subject: S9                     # every mocap subject is seen with this H36M subject's extrinsics
volume_center: [0.0, 0.0]              # world x, y (metres): each clip's mean root position goes here
volume_radius: 1.5                     # clips wandering further are shrunk towards the centre (metres)
noise: detector                        # none (exact 2D) | detector (drpose.data.detector_noise)
noise_seed: 0                          # fixed, so the detector-like inputs never change between runs
skip_actions: []                       # "Subject/Action" entries
val_clip_every: 5                      # with val_subjects empty: every 5th clip of each training subject
train_subjects: ???
val_subjects: []
test_subjects: ???                     # distinct people; never select or tune on them
