#!/usr/bin/env bash
# make reproduce-cmu: train DC-GCT + SGCT-PRM on the CMU training subjects for each protocol (detected and
# ground-truth 2D), select on the validation clips, evaluate the test subjects, run the Table 5 grid,
# and copy the checkpoints to checkpoints/cmu/<protocol>/. TABLE4=1 adds the Table 4 ablation (HTNet, and
# SGCT without the PRM). Tables land in docs/results/ (see docs/results.md), stage timings in
# docs/results/reproduce_timing.csv.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
PROTOCOLS=${PROTOCOLS:-"detector gt"}
TABLE4=${TABLE4:-0}
# Table 5 on fixed, evenly spaced test subsets (stated in the tables): H=200 or K=100 cost 200x-20,000x
# the refiner passes of H=1, K=1. H=1 is in both grids as the single-hypothesis reference.
T5_LIMIT_K1=${T5_LIMIT_K1:-1000}
T5_LIMIT_K100=${T5_LIMIT_K100:-32}
QUIET=(trainer.enable_progress_bar=false)
mkdir -p docs/results
timing=docs/results/reproduce_timing.csv
[ -f "$timing" ] || echo "stage,seconds,finished" > "$timing"

stage() {  # stage <name> <command...>: run it and log its wall time
  local name=$1 start=$SECONDS
  shift
  "$@"
  echo "$name,$((SECONDS - start)),$(date -u +%FT%TZ)" >> "$timing"
}

train_run() {  # train_run <run dir> <overrides...>; SKIP_TRAIN=1 reuses the run already in <run dir>
  local run=$1
  shift
  if [ "${SKIP_TRAIN:-0}" != 1 ]; then
    rm -rf "$run"
    stage "train $run" $PY train.py experiment=cmu hydra.run.dir="$run" "${QUIET[@]}" "$@"
  fi
}

for kp in $PROTOCOLS; do
  run=outputs/cmu/$kp
  train_run "$run" data.keypoints=$kp
  mkdir -p checkpoints/cmu/$kp
  cp "$run/checkpoints/predictor/predictor.ckpt" "$run/checkpoints/refiner/refiner.ckpt" checkpoints/cmu/$kp/
  cp "$run/results.json" docs/results/cmu_${kp}_h1k1.json
  cp "$run/per_action.csv" docs/results/cmu_${kp}_h1k1_per_action.csv
  for spec in "1 $T5_LIMIT_K1" "100 $T5_LIMIT_K100"; do
    set -- $spec
    rm -rf multirun/table5/cmu_${kp}_K$1  # a sweep folder holds one sweep (earlier jobs are refused)
    stage "table5 $kp K=$1" $PY eval.py -m experiment=table5 ckpt_path=checkpoints/cmu/$kp/refiner.ckpt \
      sampler.K=$1 data.limit=$2 sampler.H=1,10,200 hydra.sweep.dir=multirun/table5/cmu_${kp}_K$1 \
      eval.figures=0 "${QUIET[@]}"
    cp multirun/table5/cmu_${kp}_K$1/summary.csv docs/results/cmu_${kp}_table5_K$1.csv
  done
  if [ "$TABLE4" = 1 ]; then
    # HTNet with SGCT-PRM (both stages), then SGCT alone on each frozen predictor; refiner=none is the
    # predictor of those runs.
    train_run outputs/cmu/${kp}_htnet_sgct_prm data.keypoints=$kp predictor=htnet
    cp outputs/cmu/${kp}_htnet_sgct_prm/results.json docs/results/cmu_${kp}_table4_htnet_sgct_prm.json
    for p in dcgct htnet; do
      ckpt=$run/checkpoints/predictor/predictor.ckpt
      [ $p = htnet ] && ckpt=outputs/cmu/${kp}_htnet_sgct_prm/checkpoints/predictor/predictor.ckpt
      train_run outputs/cmu/${kp}_${p}_sgct data.keypoints=$kp predictor=$p predictor.ckpt="$PWD/$ckpt" refiner=sgct
      cp outputs/cmu/${kp}_${p}_sgct/results.json docs/results/cmu_${kp}_table4_${p}_sgct.json
    done
  fi
done
$PY -m drpose.results docs/results > docs/results/tables.md
echo "tables: docs/results/tables.md; timings: $timing"
