# SGCT alone (docs/method.md#refiner, without the PRM): the SGCT output is the refined pose.
# 972,680 parameters.
# Every key but `name` and `condition` is an argument of drpose.models.sgct.SGCTRefiner (see sgct_prm.yaml).
name: sgct
dim: 96
num_layers: 5
num_heads: 4
dropout: 0.1
cheb_order: 2
prm: false
window: 1              # frames of 2D in the condition: 1 as the paper; experiment=cmu_temporal: data.window
causal: ${oc.select:data.causal,false}   # with window > 1: the window ends at the refined frame
# Conditioning pose y_bar (not a model argument): flip_mean = 1/2 (f(x) + flip f(flip x)) in training and
# both flip passes; paper = f(x) in training and the normal pass, f(flip x) in the mirrored one (public code).
condition: flip_mean
