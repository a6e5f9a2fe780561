# No augmentation (the default): the training rows as read.
defaults:
  - _base
  - _self_
