# Run and sweep folders: outputs/<task>/<date>/<time>, multirun/<task>/<date>/<time>/<job>_<overrides>.
# Time has microseconds so that two runs (or sweeps) started in the same second never share a folder.
run:
  dir: ${paths.log_dir}/${task_name}/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
sweep:
  dir: ${paths.root_dir}/multirun/${task_name}/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
  subdir: ${hydra.job.num}_${drpose_dirname:${hydra.job.override_dirname}}
job:
  chdir: false
  config:
    override_dirname:
      kv_sep: "="
      item_sep: ","
      exclude_keys: [ckpt_path, experiment, logger, trainer.enable_progress_bar, eval.figures, hydra.sweep.dir, paths.root_dir, paths.shared_dir, paths.cache_dir, paths.log_dir]
callbacks:
  sweep_summary:
    _target_: drpose.reporting.sweep_summary.SweepSummaryCallback
job_logging:
  handlers:
    file:
      filename: ${hydra.runtime.output_dir}/${task_name}.log
