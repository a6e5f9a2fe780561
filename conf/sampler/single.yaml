# Single hypothesis, one DDIM step: the paper's "single hypothesis" rows (docs/method.md#evaluation-protocol).
defaults:
  - default
  - _self_

H: 1
K: 1
