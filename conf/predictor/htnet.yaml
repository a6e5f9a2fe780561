# HTNet initial predictor (docs/method.md#initial-predictors), 3,048,489 parameters with these defaults.
# Every key but `name` is an argument of drpose.models.htnet.HTNet; stage-1 training settings (loss,
# checkpoint) are under `stages.predictor` in conf/train.yaml.
name: htnet
dim: 240              # three streams of dim / 3
depth: 3
num_heads: 8
gcn_hidden: 384
mlp_hidden: 1024
dropout: 0.1
drop_path: [0.1, 0.3]  # linearly spaced over the blocks
