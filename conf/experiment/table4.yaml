# @package _global_
# Paper Table 4: predictor x refiner ablation (none = the predictor alone), each trained and evaluated
# at H=1, K=1:   python train.py -m experiment=table4 [data=cmu data.keypoints=detector]
task_name: table4
defaults:
  - override /sampler: single
hydra:
  sweeper:
    params:
      predictor: dcgct,htnet
      refiner: none,sgct,sgct_prm
