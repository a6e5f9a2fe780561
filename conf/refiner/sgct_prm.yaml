# DRPose refiner: SGCT + PRM (docs/method.md#refiner), 1,113,002 parameters with these defaults.
# Every key but `name` and `condition` is an argument of drpose.models.sgct.SGCTRefiner. Execution settings keep the
# class defaults unless added, e.g. +refiner.inference_chunk=512 (rows per slice in eval mode, same result).
name: sgct_prm
dim: 96
num_layers: 5
num_heads: 4
dropout: 0.1
cheb_order: 2          # K=2: T0, T1, T2
prm: true
prm_gate: xy           # xy as published; xyz gates all three coordinates
prm_hidden: 1024
prm_dropout: 0.5
window: 1              # frames of 2D in the condition: 1 as the paper; experiment=cmu_temporal: data.window
causal: ${oc.select:data.causal,false}   # with window > 1: the window ends at the refined frame
# Conditioning pose y_bar (not a model argument): flip_mean = 1/2 (f(x) + flip f(flip x)) in training and
# both flip passes; paper = f(x) in training and the normal pass, f(flip x) in the mirrored one (public code).
condition: flip_mean
