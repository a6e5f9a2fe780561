# CMU motion capture seen by the Human3.6M cameras (data/cmu/README.md): split from the README.
defaults:
  - _base
  - _self_

_target_: drpose.data.cmu.CMUDataModule
root: ${paths.data_dir}/cmu
file_3d: data_3d_cmu.npz
file_2d: data_2d_cmu_{keypoints}.npz     # {keypoints} is filled in by the DataModule
keypoints: detector                      # detector | gt
camera_file: cameras.json                # relative to root
units: mm
skip_actions: []                         # "Subject/Action" entries
val_clip_every: 6                        # 9 of the 71 training clips (11% of frames) are validation
train_subjects: ${drpose_protocol:cmu_train_subjects}   # drpose.protocols.CMU_TRAIN_SUBJECTS
val_subjects: []
test_subjects: ${drpose_protocol:cmu_test_subjects}     # drpose.protocols.CMU_TEST_SUBJECTS
