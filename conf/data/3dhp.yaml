# MPI-INF-3DHP test set (docs/method.md#mpi-inf-3dhp-data), from `drpose-prepare 3dhp`; test only
# (cross-dataset protocol).
defaults:
  - _base
  - _self_

_target_: drpose.data.mpi3dhp.MPIINF3DHPDataModule
root: ${paths.data_dir}/3dhp
file_test: data_test_3dhp.npz
test_subjects: [TS1, TS2, TS3, TS4, TS5, TS6]
train_subjects: []
val_subjects: []
