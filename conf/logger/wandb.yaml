# Weights & Biases. Offline unless WANDB_MODE=online or logger.wandb.offline=false; sync later with
# `wandb sync <run folder>/wandb/offline-run-*`. Jobs of one sweep share a group (the sweep folder).
wandb:
  _target_: lightning.pytorch.loggers.WandbLogger
  project: drpose
  name: null
  save_dir: ${paths.output_dir}
  offline: ${drpose_wandb_offline:}
  group: null
  tags: []
  log_model: false
