# SGCT alone (SPEC section 5 without the PRM): the SGCT output is the refined pose. 972,680 parameters.
name: sgct
dim: 96
num_layers: 5
num_heads: 4
dropout: 0.1
cheb_order: 2
prm: false
inference_chunk: 256    # rows per slice in eval mode without gradients (same result, cache-friendly)
