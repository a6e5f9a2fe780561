# python train.py [data=..] [predictor=..] [refiner=..] [sampler=..] [experiment=..]
# Stage 1 trains the predictor (skipped when stages.predictor.ckpt is given), stage 2 freezes it and
# trains the refiner (skipped when refiner=none); then the test split is evaluated exactly as eval.py does.
defaults:
  - _self_
  - data: synthetic
  - predictor: dcgct
  - refiner: sgct_prm
  - sampler: default
  - diffusion: cosine
  - augment: none
  - trainer: cpu
  - logger: csv
  - paths: default
  - hydra: default
  - experiment: null

task_name: train
seed: 1
# torch threads: auto = the free cores (drpose.threads; OMP_NUM_THREADS wins) or a number; pin it for
# bit-identical reruns (float sums depend on the thread count)
threads: auto
# Resume: "last" (the newest run of this task with a last.ckpt), a run folder, or a last.ckpt path.
ckpt_path: null

# Extra Lightning callbacks for both stages: {name: {_target_: ..., args}}.
callbacks: {}

# The optimiser factory of both stages (params -> optimiser; instantiated with _partial_, as the
# lightning-hydra-template does). Checkpoints store this config and may only name drpose classes (drpose.checkpoints.trust).
optim:
  _target_: drpose.lit.common.PublishedAdam
  _partial_: true
  lr: 5.0e-4
  amsgrad: true
  # After each epoch e (1-based): lr *= decay_every_5 if e % 5 == 0 else decay (docs/method.md#training).
  decay: 0.95
  decay_every_5: 0.5

stages:
  predictor:
    max_epochs: 5
    # A trained predictor (the predictor.ckpt of an earlier run): when given, stage 1 is skipped.
    ckpt: null
    # The stage-1 loss of each predictor (docs/method.md#training): DC-GCT is trained with the weighted
    # MPJPE, HTNet with plain MPJPE. A new predictor adds its entry, or set stages.predictor.loss directly.
    loss: ${stages.predictor.loss_by_predictor.${predictor.name}}
    loss_by_predictor: {dcgct: weighted_mpjpe, htnet: mpjpe, mlp: mpjpe, tcn: mpjpe}  # tcn: as VideoPose3D
  refiner:
    max_epochs: 10
    loss: weighted_mpjpe
    # Model selection on the validation split: single hypothesis (H=1, K=1), as the paper's tables.
    val_H: 1
    val_K: 1

# After stage 2: fit the spread's calibration on <= limit validation poses for each K (docs/uncertainty.md).
calibration:
  H: ${sampler.H}
  K: ["${sampler.K}"]
  limit: 2000
  spread: hypotheses+flip  # the sigma it scales: hypotheses+flip | hypotheses (docs/uncertainty.md)

eval:
  # Add the curve of every sampling step (labelled "per_step", never used for selection).
  per_step: false
  # Pose figures of a few fixed test samples saved into the run folder (and W&B when enabled).
  figures: 4
  # Which checkpoint of each stage is kept for the final test: best (by validation MPJPE) or last.
  select: best
