# MPI-INF-3DHP test set (SPEC section 3), from `drpose-prepare 3dhp`; test only (cross-dataset protocol).
_target_: drpose.data.mpi3dhp.MPIINF3DHPDataModule
root: ${paths.data_dir}/3dhp
file_test: data_test_3dhp.npz
test_subjects: [TS1, TS2, TS3, TS4, TS5, TS6]
train_subjects: []
val_subjects: []
batch_size: 512
eval_batch_size: null
num_workers: 0
flip_train: true
stride: 1
test_stride: 1
limit: null
