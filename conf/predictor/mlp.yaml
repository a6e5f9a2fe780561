# Residual MLP baseline of Martinez et al. (~4.3M parameters): fast tests and quick starts.
# Every key but `name` is an argument of drpose.models.mlp.MartinezMLP; stage-1 training settings (loss,
# checkpoint) are under `stages.predictor` in conf/train.yaml.
name: mlp
hidden: 1024
stages: 2
dropout: 0.5
