# Residual MLP baseline of Martinez et al. (~4.3M parameters): fast tests and quick starts.
name: mlp
# Optional path to a trained predictor checkpoint; when given, stage 1 is skipped.
ckpt: null
loss: mpjpe
hidden: 1024
stages: 2
dropout: 0.5
inference_chunk: 4096  # rows per slice in eval mode without gradients (same result)
