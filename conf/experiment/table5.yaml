# @package _global_
# Paper Table 5: strategy (average = p_agg, aggregate = j_agg) x H in {10, 200} x K in {1, 100}.
# Every job computes both strategies (and the oracles), so the grid is H x K:
#   python eval.py -m experiment=table5 ckpt_path=<refiner.ckpt>      (or: make table5 CKPT=...)
# then `python -m drpose.reporting.sweep_tables table5 <sweep folder>` prints the paper-style table.
task_name: table5
hydra:
  sweeper:
    params:
      sampler.H: 10,200
      sampler.K: 1,100
