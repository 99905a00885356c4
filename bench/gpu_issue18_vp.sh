#!/usr/bin/env bash
# Issue 18, one lent-GPU call (<= 9.5 min): the variable-projection ESL ($VARIANTS, default esl_vp_sel) on the held-out
# protocol (S, C, L: 7 folds x 3 seeds) and the paper's protocol (S, C, L: 3 seeds) side by side, then
# the other 27 shapes held out (7 folds, seed 0) until the call's deadline (a cut sweep keeps whole
# shapes: train.sweep is shape-major). Device run: bash bench/gpu_issue18_vp.sh   carry: [".whl"]
# Env: TOTAL (s, default 560), SCL_SEEDS (default 0,1,2), VARIANTS (default esl_vp_sel; esl_vp: no step selection).
# Out: vp_heldout_scl.json, vp_train_scl.json, vp_shapes27.json (+ .log), device.txt.
set -u
T0=$SECONDS
source bench/gpu_setup.sh || exit 1
export ESL_MATVEC=${ESL_MATVEC:-gather}
export XLA_PYTHON_CLIENT_PREALLOCATE=false XLA_PYTHON_CLIENT_MEM_FRACTION=0.05 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
export JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0
mkdir -p "$OUT"
sweep() {  # name, jobs, cap (s), train.sweep arguments...
  local name=$1 jobs=$2 cap=$3; shift 3
  local w=/tmp/sweep_$name; mkdir -p "$w"
  ( while sleep 15; do cp "$w/summary.json" "$OUT/$name.json" 2>/dev/null; done ) & local copier=$!
  timeout "$cap" python3 -m train.sweep --variants "${VARIANTS:-esl_vp_sel}" --jobs "$jobs" --workdir "$w" "$@" > "$OUT/$name.log" 2>&1
  kill $copier; cp "$w/summary.json" "$OUT/$name.json" 2>/dev/null
  echo "$name: $(python3 -c "import json,sys; print(len(json.load(open(sys.argv[1]))))" "$w/summary.json" 2>/dev/null) runs at $((SECONDS - T0)) s"
}
nvidia-smi --query-gpu=name --format=csv,noheader > "$OUT/device.txt"
TOTAL=${TOTAL:-560}  # s of this call for the sweeps (the third gets what the first two leave)
FIRST=$(( TOTAL - 60 < 400 ? TOTAL - 60 : 400 ))
sweep vp_heldout_scl 11 $FIRST --shapes S,C,L --protocol heldout --folds 0,1,2,3,4,5,6 --seeds "${SCL_SEEDS:-0,1,2}" --light-eval &
sweep vp_train_scl 4 $FIRST --shapes S,C,L --protocol train --seeds 0,1,2 &
wait
OTHERS=$(python3 -c "from esl_mjx.data import lasa; print(','.join(s for s in lasa.resolve_shapes('all') if s not in ('Sshape', 'CShape', 'LShape')))")
sweep vp_shapes27 15 $((TOTAL - (SECONDS - T0))) --shapes "$OTHERS" --protocol heldout --folds 0,1,2,3,4,5,6 --seeds 0 --light-eval
echo "done at $((SECONDS - T0)) s"
