#!/usr/bin/env bash
# One GPU check in under 8 minutes (step limits 60 + 180 + 90 + 120 s = 7.5 min), written to ONE json file (docs/benchmarks.md#gpu-check):
#   1. the cuda-marked tests;  2. python -m drpose.bench --device cuda (fp32 and bf16 rows);
#   3. python train.py trainer=gpu on the synthetic default, 1 epoch per stage;
#   4. eval.py with H=200, K=100 on 1,000 CMU test poses of a trained CMU checkpoint.
# Usage: bash scripts/gpu_check.sh [--device cuda|cpu] [--quick] [--out FILE] [--ckpt CKPT]
#   --device cpu --quick is the dry run: every step on the CPU with tiny sizes (checks the script itself).
# Each step has a time limit (times LIMIT_SCALE, default 1; 10 for --quick, whose CPU steps are slower than
# the GPU ones); a failed step is recorded (exit code, log tail) and the others still run.
set -u
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
DEVICE=cuda
QUICK=0
OUT=gpu_check.json
CKPT=${CKPT:-checkpoints/cmu/detector/refiner.ckpt}
while [ $# -gt 0 ]; do
  case "$1" in
    --device) DEVICE=$2; shift 2 ;;
    --quick) QUICK=1; shift ;;
    --out) OUT=$2; shift 2 ;;
    --ckpt) CKPT=$2; shift 2 ;;
    *) echo "gpu_check.sh: unknown argument $1 (expected --device, --quick, --out, --ckpt)"; exit 2 ;;
  esac
done
case "$DEVICE" in cuda|cpu) ;; *) echo "gpu_check.sh: --device must be cuda or cpu, got $DEVICE"; exit 2 ;; esac
if [ "$DEVICE" = cuda ] && ! $PY -c "import torch, sys; sys.exit(not torch.cuda.is_available())"; then
  echo "gpu_check.sh: torch sees no CUDA device; for the dry run use --device cpu --quick"; exit 2
fi
[ -f "$CKPT" ] || { echo "gpu_check.sh: --ckpt $CKPT: no such checkpoint (a CMU refiner.ckpt, or set CKPT)"; exit 2; }

WORK=$(mktemp -d "${TMPDIR:-/tmp}/gpu_check.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
TRAINER=$([ "$DEVICE" = cuda ] && echo gpu || echo cpu)
if [ $QUICK = 1 ]; then
  LIMIT_SCALE=${LIMIT_SCALE:-10}
  BENCH_ARGS="--quick --no-bf16"
  TRAIN_ARGS="data.train_clips=1 data.val_clips=1 data.test_clips=1 data.generator.frames_per_clip=12 data.batch_size=64 sampler.H=2 sampler.K=2"
  EVAL_ARGS="data.limit=16 sampler.H=4 sampler.K=2"
else
  BENCH_ARGS="--grid 200x100 --min-time 1"
  TRAIN_ARGS=""
  EVAL_ARGS="data.limit=1000 sampler.H=200 sampler.K=100"
fi

# step NAME LIMIT_S COMMAND...: runs COMMAND under `timeout`, records seconds and exit code.
step() {
  local name=$1 limit=$(( $2 * ${LIMIT_SCALE:-1} )); shift 2
  local t0=$(date +%s%3N)
  echo "== $name (limit ${limit}s): $*"
  timeout "$limit" "$@" > "$WORK/$name.log" 2>&1
  local rc=$?
  local ms=$(( $(date +%s%3N) - t0 ))
  echo "$rc $ms" > "$WORK/$name.status"
  echo "   exit $rc after $(( ms / 1000 )) s"
}

T0=$(date +%s)
step tests 60 $PY -m pytest -q -m cuda -p no:cacheprovider tests
step bench 180 $PY -m drpose.bench --device "$DEVICE" $BENCH_ARGS --out "$WORK/bench.json"
step train 90 $PY train.py trainer=$TRAINER stages.predictor.max_epochs=1 stages.refiner.max_epochs=1 logger=none \
  trainer.enable_progress_bar=false eval.figures=0 $TRAIN_ARGS hydra.run.dir="$WORK/train"
step eval 120 $PY eval.py ckpt_path="$CKPT" trainer=$TRAINER logger=none trainer.enable_progress_bar=false \
  eval.figures=0 $EVAL_ARGS hydra.run.dir="$WORK/eval"

$PY - "$WORK" "$OUT" "$DEVICE" "$QUICK" "$CKPT" "$T0" <<'EOF'
import json, os, sys, time
from pathlib import Path

import torch

work, out, device, quick, ckpt, t0 = Path(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4] == "1", sys.argv[5], float(sys.argv[6])
def load(path):
    return json.loads(path.read_text()) if path.is_file() else None
steps = {}
for name in ("tests", "bench", "train", "eval"):
    rc, ms = (work / f"{name}.status").read_text().split()
    log = (work / f"{name}.log").read_text(errors="replace").splitlines()
    steps[name] = {"exit_code": int(rc), "seconds": int(ms) / 1000, "log_tail": log[-15:]}
# pytest exits 5 when no test carries the marker: nothing failed, say so instead
if steps["tests"]["exit_code"] == 5:
    steps["tests"].update(exit_code=0, note="no cuda-marked tests collected")
steps["bench"]["result"] = load(work / "bench.json")
steps["train"]["result"] = load(work / "train" / "results.json")
steps["eval"]["result"] = load(work / "eval" / "results.json")
result = {
    "device": device, "quick": quick, "checkpoint": ckpt, "torch": torch.__version__,
    "device_name": torch.cuda.get_device_name() if device == "cuda" else "cpu",
    "total_seconds": time.time() - t0, "ok": all(s["exit_code"] == 0 for s in steps.values()), "steps": steps,
}
Path(out).write_text(json.dumps(result, indent=2) + "\n")
print(f"wrote {out}: " + ", ".join(f"{k} exit {v['exit_code']} ({v['seconds']:.0f} s)" for k, v in steps.items()))
sys.exit(0 if result["ok"] else 1)
EOF
