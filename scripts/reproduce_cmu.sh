#!/usr/bin/env bash
# make reproduce-cmu: train DC-GCT + SGCT-PRM on the CMU training subjects for each protocol (detected and
# ground-truth 2D), select on the validation clips, evaluate the test subjects, run the Table 5 grid,
# and copy the checkpoints to checkpoints/cmu/<protocol>/. Tables land in docs/results/ (see docs/results.md).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
PROTOCOLS=${PROTOCOLS:-"detector gt"}
# Table 5 on fixed, evenly spaced test subsets (stated in the tables): H=200 or K=100 cost 200x-2000x
# more than H=1, K=1.
T5_LIMIT_K1=${T5_LIMIT_K1:-1000}
T5_LIMIT_K100=${T5_LIMIT_K100:-16}
mkdir -p docs/results
for kp in $PROTOCOLS; do
  run=outputs/cmu/$kp
  # SKIP_TRAIN=1 re-evaluates the models of an earlier run instead of training again.
  if [ "${SKIP_TRAIN:-0}" != 1 ]; then
    rm -rf "$run"
    $PY train.py experiment=cmu data.keypoints=$kp hydra.run.dir=$run trainer.enable_progress_bar=false
  fi
  mkdir -p checkpoints/cmu/$kp
  cp "$run/checkpoints/predictor/predictor.ckpt" "$run/checkpoints/refiner/refiner.ckpt" checkpoints/cmu/$kp/
  cp "$run/results.json" docs/results/cmu_${kp}_h1k1.json
  cp "$run/per_action.csv" docs/results/cmu_${kp}_h1k1_per_action.csv
  # K=1 also at H=1 on the same subset, the single-hypothesis reference for the aggregation rows.
  for spec in "1 $T5_LIMIT_K1 1,10,200" "100 $T5_LIMIT_K100 10,200"; do
    set -- $spec
    $PY eval.py -m experiment=table5 ckpt_path=checkpoints/cmu/$kp/refiner.ckpt sampler.K=$1 data.limit=$2 sampler.H=$3 \
      hydra.sweep.dir=multirun/table5/cmu_${kp}_K$1 trainer.enable_progress_bar=false eval.figures=0
    cp multirun/table5/cmu_${kp}_K$1/summary.csv docs/results/cmu_${kp}_table5_K$1.csv
  done
done
$PY -m drpose.results docs/results > docs/results/tables.md
echo "tables: docs/results/tables.md"
