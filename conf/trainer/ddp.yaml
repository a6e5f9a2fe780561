# Multi-GPU data parallel. Metrics are sum-state torchmetrics, so the numbers match a single process.
defaults:
  - cpu
accelerator: gpu
devices: -1
strategy: ddp
sync_batchnorm: true
