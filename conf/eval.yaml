# python eval.py ckpt_path=<refiner.ckpt | predictor.ckpt | run folder> [sampler.H=.. sampler.K=..] [data=..]
# Data, predictor and refiner come from the checkpoint; `data=<name>` or data.* overrides replace them.
defaults:
  - _self_
  - sampler: default
  - trainer: cpu
  - logger: none
  - paths: default
  - hydra: default
  - data: from_ckpt
  - experiment: null

task_name: eval
seed: 1
# torch threads: auto = the free cores (drpose.threads; OMP_NUM_THREADS wins) or a number; pin it for
# bit-identical reruns (float sums depend on the thread count)
threads: auto
ckpt_path: ???

eval:
  # test, or val: the validation clips of the training subjects (for choices such as K, never the test set)
  split: test
  per_step: false
  # Uncertainty calibration (docs/uncertainty.md): stored (the checkpoint's, for this K) | fit (eval.split=val) | none
  calibrate: stored
  # The sigma the calibration scales (docs/uncertainty.md): hypotheses+flip | hypotheses. Used by
  # eval.calibrate=fit and without a stored calibration; a stored one applies the spread it was fitted on.
  spread: hypotheses+flip
  figures: 4
  # The smoothed baseline (docs/temporal.md): none | fit (eval.split=val: choose a Savitzky-Golay or One-Euro
  # smoother on validation, stored as <ckpt>.smooth.json) | val (test: add smooth/<reduction>/* keys)
  smooth: none
  smooth_causal: false  # choose among causal smoothers only
