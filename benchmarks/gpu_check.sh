#!/usr/bin/env bash
# The GPU figures of docs/performance.md ("GPU") in one device call: the sampling benchmark of the
# paper config in f32 (xla attention) and bf16 + fused attention, the default model, and the
# train step. Every command has its own time limit, so one that hangs does not take the rest.
#
#   make gpu-wheels                       # here (needs PyPI): .gpu_wheels/, the one package the
#                                         # device image lacks (ml-collections; see docs)
#   bash benchmarks/gpu_check.sh          # on the device, carrying .gpu_wheels; JSON to $OUT
#   QUICK=1 bash benchmarks/gpu_check.sh  # the same commands at toy size (checks the plumbing)
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-out/gpu}
PY=${PY:-python3}
mkdir -p "$OUT"
if compgen -G ".gpu_wheels/*.whl" >/dev/null; then
  "$PY" -m pip install -q --no-deps --target /tmp/unimate_deps .gpu_wheels/*.whl
fi
export PYTHONPATH="$PWD:/tmp/unimate_deps${PYTHONPATH:+:$PYTHONPATH}"
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv
"$PY" -c "import jax, flax; print('jax', jax.__version__, 'flax', flax.__version__, jax.devices())"

if [ -n "${QUICK:-}" ]; then  # toy sizes: every command runs, nothing is a figure
  PAPER=configs/tiny.py; DEFAULT=configs/tiny.py; SIZES="--frames 8 --joints 8"; LIMIT=300
else
  PAPER=configs/paper.py; DEFAULT=configs/default.py; SIZES=""; LIMIT=140  # 4 x 140 s fits one 10-minute device call
fi
run() {  # name, then the command; its output goes to $OUT/name.log and the terminal
  local name=$1; shift
  echo "== $name: $*"
  timeout "$LIMIT" "$@" 2>&1 | tee "$OUT/$name.log"
  echo "== $name: exit ${PIPESTATUS[0]}"
}
S="benchmarks/bench_sampling.py --clip-batches 1,16 --scan-steps 10 --repeats 3 --compile-config= $SIZES"
run sampling_paper_f32 "$PY" $S --config "$PAPER" --batches 1,2,16 --json "$OUT/sampling_paper_f32.json"
run sampling_paper_bf16_fused "$PY" $S --config "$PAPER:bf16,fused" --batches 1,2,16 --no-breakdown \
  --json "$OUT/sampling_paper_bf16_fused.json"
run sampling_default "$PY" $S --config "$DEFAULT" --batches 1,2,16 --no-breakdown --json "$OUT/sampling_default.json"
run train_paper_bf16 "$PY" benchmarks/bench_train.py --configs "$PAPER:bf16" --batch 8 \
  $SIZES --json "$OUT/train_paper_bf16.json"
