# Single hypothesis, one DDIM step: the paper's "single hypothesis" rows (SPEC 9).
defaults:
  - default
  - _self_

H: 1
K: 1
