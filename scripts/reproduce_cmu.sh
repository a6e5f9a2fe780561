#!/usr/bin/env bash
# make reproduce-cmu: the CMU benchmark from scratch (docs/results.md). For each protocol (PROTOCOLS:
# detected and ground-truth 2D) and seed (SEEDS, default "1"; SEEDS="1 2 3" for mean ± sd): the recipe
# trained with experiment=cmu (conf/experiment/cmu.yaml), its full test set at H=10, K=1 (JPMA), and with
# COMPARE=<refiner ...> (e.g. COMPARE=sgct_prm) each of those refiners trained on the same frozen predictor
# (files cmu_<kp>_s<seed>_<refiner>*); every kept epoch is chosen on the validation person. For the first seed only: its checkpoints go to checkpoints/cmu/<protocol>/, and
# for the protocols in TABLE5 (default: detector) the Table 5 grid runs on fixed test subsets, STOP=1 (the
# default) chooses the DDIM stopping step on the validation person (sampler.stop=fit) and reports K=100
# both at the last and at that step; TABLE4=1 adds HTNet's Table 4 rows.
# Every file goes to RESULTS (default docs/results); RESULTS/manifest.txt lists the files this invocation
# wrote and `python -m drpose.reporting.cmu_tables` builds RESULTS/tables.md from those alone (never from files of
# earlier runs). Wall time of each stage: RESULTS/reproduce_timing.csv. SKIP_TRAIN=1 reuses the training
# runs already in RUNS (default outputs/cmu; the manifest says so). TEMPORAL=1 also trains the temporal recipe
# (experiment=cmu_temporal, docs/temporal.md: the same recipe with the TCN over 27 frames) per protocol and seed,
# as protocol <protocol>-temporal: its files cmu_<protocol>-temporal_s<seed>_*, its first seed's checkpoints
# in checkpoints/cmu/<protocol>-temporal/.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
PROTOCOLS=${PROTOCOLS:-"detector gt"}
SEEDS=${SEEDS:-1}
TABLE4=${TABLE4:-0}
COMPARE=${COMPARE:-}                   # refiner configs also trained on each seed's frozen predictor
if [ -n "${SGCT:-}" ]; then  # the switch of rounds 3-4 (docs/results.md's commands of that time)
  echo "reproduce_cmu.sh: SGCT=$SGCT is no longer read: name the refiners to train beside the recipe, e.g. COMPARE=sgct" >&2
  exit 2
fi
TABLE5=${TABLE5-detector}             # protocols that get the Table 5 grid (first seed); TABLE5= for none
H10=${H10:-1}                         # 1: each seed's full test set at H=10, K=1
STOP=${STOP:-1}
TEMPORAL=${TEMPORAL:-0}               # 1: also the temporal recipe (experiment=cmu_temporal), protocol <kp>-temporal
RESULTS=${RESULTS:-docs/results}
RUNS=${RUNS:-outputs/cmu}              # training run folders
CKPTS=${CKPTS:-checkpoints/cmu}        # the first seed's checkpoints, per protocol
SWEEPS=${SWEEPS:-multirun/table5}      # Table 5 sweep folders
TRAIN_ARGS=${TRAIN_ARGS:-}             # extra train.py overrides (e.g. a smoke test); the recipe is experiment=cmu
EVAL_ARGS=${EVAL_ARGS:-}               # extra overrides of the H=10 eval (e.g. data.limit for a smoke test)
# Table 5 on fixed, evenly spaced test subsets (stated in the tables): H=200 or K=100 cost 200x-20,000x
# the refiner passes of H=1, K=1. H=1 is in both grids as the single-hypothesis reference.
T5_LIMIT_K1=${T5_LIMIT_K1:-1000}
T5_LIMIT_K100=${T5_LIMIT_K100:-32}
STOP_VAL_LIMIT=${STOP_VAL_LIMIT:-64}  # validation poses of the stopping-step choice (evenly spaced)
QUIET=(trainer.enable_progress_bar=false)
# CPU float reductions, hence the trained weights, depend on torch's thread count: pin it so that a rerun
# on another machine (or under another load) gives the same numbers. results.json records it (provenance).
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2}
if [ -n "$COMPARE" ]; then  # a compared refiner must differ from the recipe's: checked before hours of training
  # shellcheck disable=SC2086  # TRAIN_ARGS is a list of overrides
  recipe_refiner=$($PY -c 'import sys, drpose.cli.hydra_config; from hydra import compose, initialize_config_dir
from drpose.locations import conf_dir
initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3")
print(compose("train", overrides=sys.argv[1:]).refiner.name)' experiment="${EXPERIMENT:-cmu}" $TRAIN_ARGS)
  for refiner in $COMPARE; do
    if [ "$refiner" = "$recipe_refiner" ]; then
      echo "reproduce_cmu.sh: COMPARE=$COMPARE names the recipe's own refiner ($recipe_refiner): name another one" >&2
      exit 2
    fi
  done
fi
mkdir -p "$RESULTS"
manifest=$RESULTS/manifest.txt
timing=$RESULTS/reproduce_timing.csv
dirty=$(git status --porcelain -- src conf scripts 2>/dev/null | head -1)
{
  echo "# scripts/reproduce_cmu.sh, started $(date -u +%FT%TZ) at commit $(git rev-parse --short HEAD 2>/dev/null || echo '?')${dirty:+ with uncommitted changes in src/, conf/ or scripts/}"
  echo "# PROTOCOLS=$PROTOCOLS SEEDS=$SEEDS COMPARE=$COMPARE TABLE5=$TABLE5 H10=$H10 TABLE4=$TABLE4 STOP=$STOP SKIP_TRAIN=${SKIP_TRAIN:-0} OMP_NUM_THREADS=$OMP_NUM_THREADS"
  echo "reproduce_timing.csv"
} > "$manifest"
echo "protocol,seed,run,stage,seconds,finished" > "$timing"

keep() {  # keep <file> <name>: copy a result into RESULTS and list it in the manifest
  cp "$1" "$RESULTS/$2"
  echo "$2" >> "$manifest"
}

log_time() {  # log_time <protocol> <seed> <run> <stage> <seconds>
  echo "$1,$2,$3,$4,$5,$(date -u +%FT%TZ)" >> "$timing"
}

train_run() {  # train_run <protocol> <seed> <run dir> <name> <overrides...>: train, keep results and validation
  local kp=$1 seed=$2 run=$3 name=$4 start=$SECONDS
  shift 4
  if [ "${SKIP_TRAIN:-0}" = 1 ]; then
    echo "# $name: the training run in $run was reused (SKIP_TRAIN=1), not made by this invocation" >> "$manifest"
  else
    rm -rf "$run"
    # shellcheck disable=SC2086  # TRAIN_ARGS is a list of overrides
    $PY train.py experiment="${EXPERIMENT:-cmu}" data.keypoints="$kp" seed="$seed" hydra.run.dir="$run" "${QUIET[@]}" \
      "$@" $TRAIN_ARGS
    $PY -m drpose.reporting.cmu_tables --stage-times "$run" $((SECONDS - start)) | while IFS=, read -r st sec; do
      log_time "$kp" "$seed" "$run" "$st" "$sec"
    done
  fi
  keep "$run/results.json" "$name.json"
  $PY -m drpose.reporting.cmu_tables --validation "$run" > "$RESULTS/${name}_val.csv"
  echo "${name}_val.csv" >> "$manifest"
}

table5() {  # table5 <protocol> <K> <limit> <name> <overrides...>: one H sweep, its summary kept as <name>.csv
  local kp=$1 k=$2 limit=$3 name=$4 sweep=$SWEEPS/$4 start=$SECONDS
  shift 4
  rm -rf "$sweep"  # a sweep folder holds one sweep (earlier jobs are refused)
  $PY eval.py -m experiment=table5 ckpt_path=$CKPTS/$kp/refiner.ckpt sampler.K="$k" data.limit="$limit" \
    sampler.H=1,10,200 hydra.sweep.dir="$sweep" eval.figures=0 "${QUIET[@]}" "$@"
  keep "$sweep/summary.csv" "$name.csv"
  log_time "$kp" "$seed" "$sweep" "table5" $((SECONDS - start))
}

h10() {  # h10 <protocol> <seed> <run dir> <name>: the run's full test set at H=10, K=1, kept as <name>.json
  local kp=$1 seed=$2 run=$3 start=$SECONDS
  # data=cmu's test split; a temporal checkpoint keeps its own data config (its window)
  local data=(data=cmu data.keypoints="$kp")
  [ "${EXPERIMENT:-cmu}" = cmu ] || data=(data.keypoints="$kp")
  # shellcheck disable=SC2086  # EVAL_ARGS is a list of overrides
  $PY eval.py ckpt_path="$run/checkpoints/refiner/refiner.ckpt" "${data[@]}" sampler.H=10 \
    sampler.K=1 hydra.run.dir="$run/h10k1" "${QUIET[@]}" $EVAL_ARGS
  keep "$run/h10k1/results.json" "$4.json"
  log_time "$kp" "$seed" "$run/h10k1" "test H=10" $((SECONDS - start))
}

seed_run() {  # seed_run <protocol> <seed> <name>: one seed's training, its H=1 files and its H=10 test
  local kp=$1 seed=$2 name=$3 run=$RUNS/${3}_s$2
  train_run "$kp" "$seed" "$run" "cmu_${name}_s${seed}_h1k1"
  keep "$run/per_action.csv" "cmu_${name}_s${seed}_h1k1_per_action.csv"
  [ "$H10" = 1 ] && h10 "$kp" "$seed" "$run" "cmu_${name}_s${seed}_h10k1"
  return 0
}

for kp in $PROTOCOLS; do
  first=1
  for seed in $SEEDS; do
    run=$RUNS/${kp}_s$seed
    seed_run "$kp" "$seed" "$kp"
    if [ "$TEMPORAL" = 1 ]; then
      EXPERIMENT=cmu_temporal seed_run "$kp" "$seed" "$kp-temporal"
      if [ "$first" = 1 ]; then
        mkdir -p "$CKPTS/$kp-temporal"
        cp "$RUNS/$kp-temporal_s$seed/checkpoints/predictor/predictor.ckpt" \
          "$RUNS/$kp-temporal_s$seed/checkpoints/refiner/refiner.ckpt" "$CKPTS/$kp-temporal/"
      fi
    fi
    for refiner in $COMPARE; do
      predictor="$(cd "$run" && pwd)/checkpoints/predictor/predictor.ckpt"
      name=cmu_${kp}_s${seed}_$refiner
      train_run "$kp" "$seed" "$RUNS/${kp}_s${seed}_$refiner" "$name" refiner="$refiner" \
        stages.predictor.ckpt="$predictor"
      [ "$H10" = 1 ] && h10 "$kp" "$seed" "$RUNS/${kp}_s${seed}_$refiner" "${name}_h10k1"
    done
    [ "$first" = 1 ] || continue
    first=0
    mkdir -p "$CKPTS/$kp"
    rm -f "$CKPTS/$kp"/*.stop.json  # stopping steps of an earlier refiner.ckpt
    cp "$run/checkpoints/predictor/predictor.ckpt" "$run/checkpoints/refiner/refiner.ckpt" "$CKPTS/$kp/"
    case " $TABLE5 " in
      *" $kp "*)
        table5 "$kp" 1 "$T5_LIMIT_K1" "cmu_${kp}_table5_K1"
        if [ "$STOP" = 1 ]; then
          # The stopping step of every (H, K=100) on the validation person, then applied to the test subset.
          table5 "$kp" 100 "$STOP_VAL_LIMIT" "cmu_${kp}_val_stop_K100" eval.split=val sampler.stop=fit
          keep "$CKPTS/$kp/refiner.stop.json" "cmu_${kp}_refiner.stop.json"
          table5 "$kp" 100 "$T5_LIMIT_K100" "cmu_${kp}_table5_K100" sampler.stop=val
        else
          table5 "$kp" 100 "$T5_LIMIT_K100" "cmu_${kp}_table5_K100"
        fi ;;
    esac
    if [ "$TABLE4" = 1 ]; then
      # HTNet with SGCT-PRM (both stages), then SGCT alone on its frozen predictor; refiner=none is the
      # predictor of those runs. The DC-GCT rows are this seed's runs above.
      htnet=$RUNS/${kp}_s${seed}_htnet_sgct_prm
      train_run "$kp" "$seed" "$htnet" "cmu_${kp}_table4_htnet_sgct_prm" predictor=htnet
      train_run "$kp" "$seed" "$RUNS/${kp}_s${seed}_htnet_sgct" "cmu_${kp}_table4_htnet_sgct" predictor=htnet \
        refiner=sgct stages.predictor.ckpt="$(cd "$htnet" && pwd)/checkpoints/predictor/predictor.ckpt"
    fi
  done
done
$PY -m drpose.reporting.cmu_tables "$RESULTS" > "$RESULTS/tables.md"
echo "tables: $RESULTS/tables.md (from the files in $manifest); timings: $timing"
