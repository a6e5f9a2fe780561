# The embedded default dataset (drpose.data.synthetic): synthetic people driven by a joint-angle model,
# seen by the Human3.6M cameras. Generated on first use into ${paths.cache_dir}/synthetic-<hash>/ (the
# hash covers every setting below that changes the files), so nothing has to be downloaded.
# Default size: train 4 people x 8 clips x 50 frames x 4 cameras = 6,400 rows (12,800 with flip),
# val 1,200 rows, test 2,000 rows.
defaults:
  - _base
  - noise_config: detector     # drpose.data.detector_noise.DetectorNoiseConfig's defaults (pixels)
  - _self_

_target_: drpose.data.synthetic.SyntheticDataModule
cache_dir: ${paths.cache_dir}
camera_file: ${paths.h36m_cameras}     # each subject is seen by the cameras of the same-named H36M subject
keypoints: detector                    # detector | gt
motion_seed: 0                         # the 3D motion
noise_seed: 1                          # the detector-like 2D errors (fixed: test inputs never change)
train_clips: 8                         # clips per training subject
val_clips: 6                           # clips per validation subject
test_clips: 5                          # clips per test subject
generator:
  fps: 50.0
  frames_per_clip: 50
  motions: [Walk, Jog, Wave, Squat, Turn, Reach]
  height_std: 0.05                     # per-person overall scale, relative std
  bone_std: 0.03                       # per-person, per-bone relative std (left/right alike)
  angle_noise_deg: 3.0                 # smoothed noise added to every joint angle
  angle_noise_smooth_s: 0.15
  volume_center: [0.0, 0.0]            # world x, y (metres) of the capture-volume centre
  volume_radius: 1.5                   # the root stays within this distance of it (metres)
train_subjects: [S1, S5, S6, S7]
val_subjects: [S8]
test_subjects: [S9, S11]               # distinct people, never used for selection
val_clip_every: 0                      # only used when val_subjects is empty
