# DC-GCT initial predictor (SPEC section 4), 2,069,827 parameters with these defaults.
name: dcgct
# Optional path to a trained predictor checkpoint; when given, stage 1 is skipped.
ckpt: null
# Training loss of stage 1 (SPEC section 4: DC-GCT uses the weighted MPJPE).
loss: weighted_mpjpe
dim: 160
depth: 3
num_heads: 8
local_dim: 32         # chain 1 width; chain 2 gets dim - local_dim
dropout: 0.1
gcn_dropout: 0.05
drop_path: [0.1, 0.3]  # linearly spaced over the blocks
inference_chunk: 256   # rows per slice in eval mode without gradients (same result, cache-friendly)
