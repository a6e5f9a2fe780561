# Loader settings of every DataModule (drpose.data.datamodule.PoseDataModule), included first by each
# data option with `defaults: [_base, _self_]` (so an option's own value wins). Not a dataset by itself.
batch_size: 512
eval_batch_size: null                  # null = batch_size
num_workers: 0
flip_train: true                       # every training frame also seen mirrored
stride: 1                              # every n-th frame of each training/validation clip
test_stride: 1
limit: null                            # most rows per split (evenly spaced), null = all
window: 1                              # frames of 2D per sample (odd; 1 = single-frame): cmu, h36m, synthetic, mocap
causal: false                          # window ends at the sample's frame (no future frame) instead of centring on it
seed: ${oc.select:seed,1}              # training-batch shuffling: the run's seed (every dataset)
augment: ${oc.select:augment,null}       # the training augmentation: the run's `augment` group (train.py)
