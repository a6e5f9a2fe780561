# eval.py default: take the data config stored in the checkpoint. Any key set here (non-null) replaces
# the checkpoint's value, so `python eval.py ckpt_path=.. data.test_subjects=[CMU01] data.limit=500`
# works for every dataset. Choose another dataset with `data=<name>` instead.
_from_ckpt_: true
root: null
path: null
keypoints: null
noise: null
train_subjects: null
val_subjects: null
val_clip_every: null
test_subjects: null
stride: null
test_stride: null
limit: null
batch_size: null
eval_batch_size: null
num_workers: null
