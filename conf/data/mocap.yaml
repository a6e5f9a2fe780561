# Your own 3D-only motion capture (drpose.data.mocap): a positions_3d .npz such as the output of
# `drpose-prepare mocap`, seen by the four Human3.6M cameras, 2D by projection (+ detector-like errors).
# The derived files are cached in ${paths.cache_dir}/mocap-<hash>/ (hash of the source file and of every
# setting below that changes them). Usage: python train.py data=mocap data.path=/data/data_3d_mine.npz
#   data.train_subjects=[..] data.test_subjects=[..]
_target_: drpose.data.mocap.MocapDataModule
path: ???                              # the mocap .npz: {subject: {action: (frames, 17, 3)}}
cache_dir: ${paths.cache_dir}
camera_file: ${paths.h36m_cameras}
units: mm                              # the source file's units: m | cm | mm
up_axis: z                             # the source file's up axis: z | y (y up: (x, y, z) -> (x, -z, y))
camera_subject: S9                     # every mocap subject is seen with this H36M subject's extrinsics
volume_center: [0.0, 0.0]              # world x, y (metres): each clip's mean root position goes here
volume_radius: 1.5                     # clips wandering further are shrunk towards the centre (metres)
noise: detector                        # none (exact 2D) | detector (drpose.data.noise)
noise_seed: 0                          # fixed, so the detector-like inputs never change between runs
noise_config:                          # drpose.data.noise.DetectorNoiseConfig (pixels)
  # Hip RHip RKnee RFoot LHip LKnee LFoot Spine Thorax Neck Head LSho LElb LWri RSho RElb RWri
  sigma_px: [4.0, 4.5, 5.5, 6.0, 4.5, 5.5, 6.0, 4.0, 4.0, 4.5, 5.0, 4.5, 7.0, 8.0, 4.5, 7.0, 8.0]
  frame_correlation: 0.8
  p_outlier: 0.01
  sigma_outlier_px: 30.0
  p_limb_swap_start: 0.004
  limb_swap_frames: [3, 12]
skip_actions: []                       # "Subject/Action" entries
val_clip_every: 5                      # with val_subjects empty: every 5th clip of each training subject
train_subjects: ???
val_subjects: []
test_subjects: ???                     # distinct people; never select or tune on them
batch_size: 512
eval_batch_size: null
num_workers: 0
flip_train: true
stride: 1
test_stride: 1
limit: null
seed: ${oc.select:seed,1}              # training-batch shuffling (the run's seed)
