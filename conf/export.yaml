# drpose-export ckpt_path=<refiner.ckpt | run folder> [format=onnx] [out_dir=...]
# Writes predictor.onnx (flip TTA inside), ddim_step.onnx (one DDIM step, flip TTA inside) and sampler.json.
defaults:
  - _self_
  - paths: default
  - hydra: default

task_name: export
# torch threads: auto = the free cores (drpose.threads; OMP_NUM_THREADS wins) or a number
threads: auto
ckpt_path: ???
format: onnx        # registry drpose.export.cli.FORMATS
out_dir: null       # default: the run folder (outputs/export/<date>/<time>)
opset: 18
# After writing, run both paths on this many synthetic 2D poses (H=2, K=2, the checkpoint's seed) and
# store the largest coordinate difference in sampler.json; 0 skips the check.
check_poses: 8
