# DDP simulated on the CPU with two processes (gloo): checks multi-process code paths without GPUs.
defaults:
  - cpu
accelerator: cpu
devices: 2
strategy: ddp
