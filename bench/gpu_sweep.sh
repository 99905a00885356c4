#!/usr/bin/env bash
# One lent-GPU call: a train.sweep over VARIANTS x SHAPES x FOLDS (env; LIGHT=1: --light-eval), JOBS processes sharing the GPU,
# summary.json copied into $OUT every 15 s (a call cut at its limit still returns what finished).
set -uo pipefail
source bench/gpu_setup.sh || exit 1
export XLA_PYTHON_CLIENT_PREALLOCATE=false XLA_PYTHON_CLIENT_MEM_FRACTION=0.06 OMP_NUM_THREADS=2 OPENBLAS_NUM_THREADS=2 MKL_NUM_THREADS=2
export JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0
NAME=${NAME:-summary}; W=/tmp/sweep_$NAME; mkdir -p "$W" "$OUT"
( while sleep 15; do cp "$W/summary.json" "$OUT/$NAME.json" 2>/dev/null; done ) & COPIER=$!
python3 -m train.sweep --variants "$VARIANTS" --shapes "${SHAPES:-S,C,L}" --folds "${FOLDS:-0,3,6}" \
  --protocol "${PROTOCOL:-heldout}" --seeds "${SEEDS:-0}" --jobs "${JOBS:-8}" --workdir "$W" ${LIGHT:+--light-eval} 2>&1 | tee "$OUT/$NAME.log"
kill $COPIER; cp "$W/summary.json" "$OUT/$NAME.json"; nvidia-smi --query-gpu=name --format=csv,noheader > "$OUT/device.txt"
