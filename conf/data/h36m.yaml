# Human3.6M in the VideoPose3D layout (docs/method.md#human36m-data). Files from `drpose-prepare h36m`
# under root.
defaults:
  - _base
  - _self_

_target_: drpose.data.h36m.H36MDataModule
root: ${paths.data_dir}/h36m
file_3d: data_3d_h36m.npz
file_2d: data_2d_h36m_{keypoints}.npz    # {keypoints} is filled in by the DataModule
keypoints: cpn_ft_h36m_dbb               # gt | cpn_ft_h36m_dbb | any data_2d_h36m_<suffix>.npz
camera_file: ${paths.data_dir}/h36m_cameras.json   # null = the copy carried in the package
units: m
skip_actions: []                         # "Subject/Action" entries
skip_s11_directions: true                # as VideoPose3D's evaluation (about 1 mm on the average)
val_clip_every: 10                       # every 10th clip of each training subject is validation (default); 0 = the paper protocol: all clips trained, last epoch kept
train_subjects: [S1, S5, S6, S7, S8]
val_subjects: []
test_subjects: [S9, S11]
