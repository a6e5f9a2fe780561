# HTNet initial predictor (SPEC section 4), 3,048,489 parameters with these defaults.
name: htnet
# Optional path to a trained predictor checkpoint; when given, stage 1 is skipped.
ckpt: null
# Training loss of stage 1 (SPEC section 4: HTNet uses the plain MPJPE).
loss: mpjpe
dim: 240              # three streams of dim / 3
depth: 3
num_heads: 8
gcn_hidden: 384
mlp_hidden: 1024
dropout: 0.1
drop_path: [0.1, 0.3]  # linearly spaced over the blocks
inference_chunk: 256   # rows per slice in eval mode without gradients (same result, cache-friendly)
