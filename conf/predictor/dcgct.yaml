# DC-GCT initial predictor (docs/method.md#initial-predictors), 2,069,827 parameters with these defaults.
# Every key but `name` is an argument of drpose.models.dcgct.DCGCT; stage-1 training settings (loss,
# checkpoint) are under `stages.predictor` in conf/train.yaml.
name: dcgct
dim: 160
depth: 3
num_heads: 8
local_dim: 32         # chain 1 width; chain 2 gets dim - local_dim
dropout: 0.1
gcn_dropout: 0.05
drop_path: [0.1, 0.3]  # linearly spaced over the blocks
