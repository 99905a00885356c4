#!/usr/bin/env bash
# Training pipelines on one GPU, by section, from the repo root:  bash scripts/gpu_train.sh SECTION...
#   sweep      train.sweep over VARIANTS (required) x SHAPES (S,C,L) x FOLDS (0,3,6) x SEEDS (0), PROTOCOL (heldout), JOBS (8)
#              processes sharing the GPU, LIGHT=1: --light-eval; $OUT/$NAME.json (the summary) copied every 15 s.
#   multitask  Table 2's models on the paper's letters, both protocols: ESL (ridge warm start + BPTT, its warm start
#              scored too), ESN, FF, FF + Ens (FF's checkpoints), $JOBS (10) train.lasa_multi processes sharing the
#              GPU until LIMIT (530) s after the start, finished runs gathered every 20 s into $OUT/heldout.json, train.json,
#              table.md and progress.tgz (what RESUME, a carried progress.tgz or its folder, needs to go on).
#              Env: SEEDS (0,1,2), FOLDS (0..6), SHAPES (paper), PROTOCOLS (heldout,train), MODELS (esl,ffpair,esn),
#              MEM (GPU memory fraction a process, 0.08), THREADS (host BLAS threads a process, 2), PRECISION
#              (jax_default_matmul_precision, highest), STEPS (every run's --steps), ESL_ARGS, W (work folder).
#              One multi-task ESL fold can take most of LIMIT alone: e.g. MODELS=esl FOLDS=0,1,2 JOBS=3 PROTOCOLS=heldout.
# Each section runs in its own subshell (its environment stays its own). Setup: bench/gpu_setup.sh.
set -uo pipefail
cd "$(dirname "$0")/.."
[ $# -gt 0 ] || { awk 'NR > 1 && !/^#/ { exit } NR > 1 { sub(/^# ?/, ""); print }' "$0"; exit 2; }
for s in "$@"; do case "$s" in sweep|multitask) ;; *) echo "unknown section $s; known: sweep multitask"; exit 2 ;; esac; done
T_CALL=$(date +%s)
source bench/gpu_setup.sh || exit 1
export OUT="${OUT:-runs/gpu_train}"

sweep() {
  export XLA_PYTHON_CLIENT_PREALLOCATE=false XLA_PYTHON_CLIENT_MEM_FRACTION=0.06 OMP_NUM_THREADS=2 OPENBLAS_NUM_THREADS=2 MKL_NUM_THREADS=2
  export JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0
  NAME=${NAME:-summary}; W=/tmp/sweep_$NAME; mkdir -p "$W" "$OUT"
  ( while sleep 15; do cp "$W/summary.json" "$OUT/$NAME.json" 2>/dev/null; done ) & COPIER=$!
  python3 -m train.sweep --variants "$VARIANTS" --shapes "${SHAPES:-S,C,L}" --folds "${FOLDS:-0,3,6}" \
    --protocol "${PROTOCOL:-heldout}" --seeds "${SEEDS:-0}" --jobs "${JOBS:-8}" --workdir "$W" ${LIGHT:+--light-eval} 2>&1 | tee "$OUT/$NAME.log"
  kill $COPIER; cp "$W/summary.json" "$OUT/$NAME.json"; nvidia-smi --query-gpu=name --format=csv,noheader > "$OUT/device.txt"
}

multitask() {
  T0=$T_CALL  # LIMIT counts from the start of the call
  export XLA_PYTHON_CLIENT_PREALLOCATE=false XLA_PYTHON_CLIENT_MEM_FRACTION=${MEM:-0.08}
  # the float64 ridge Gram matrices and solves run on the host, per process: JOBS x THREADS <= the cores
  export OMP_NUM_THREADS=${THREADS:-2} OPENBLAS_NUM_THREADS=${THREADS:-2} MKL_NUM_THREADS=${THREADS:-2}
  export JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0
  # every float32 product at full precision: a GPU's default TF32 would round the drive the ridge readout is fitted on
  export JAX_DEFAULT_MATMUL_PRECISION=${PRECISION:-highest}
  export W=${W:-/tmp/multitask} SHAPES=${SHAPES:-paper} END=$((T0 + ${LIMIT:-530})) STEPS=${STEPS:-}
  SEEDS=${SEEDS:-0,1,2} PROTOCOLS=${PROTOCOLS:-heldout,train} FOLDS=${FOLDS:-0,1,2,3,4,5,6} MODELS=${MODELS:-esl,ffpair,esn}
  mkdir -p "$W/heldout" "$W/train" "$W/logs" "$OUT"
  if [ -f "${RESUME:-}" ]; then tar -xzf "$RESUME" -C "$W"; elif [ -n "${RESUME:-}" ]; then cp -r "$RESUME"/. "$W"/; fi
  nvidia-smi --query-gpu=name --format=csv,noheader > "$OUT/device.txt" 2>&1

  one() {  # PROTOCOL MODEL SEED [FOLD]: one train.lasa_multi run, killed at the deadline
    local p=$1 m=$2 s=$3 f=${4:-} left name args
    name=${m}_s${s}${f:+_f$f}; left=$((END - $(date +%s)))
    [ "$left" -gt 60 ] || { echo "skipped (deadline)" > "$W/logs/${p}_$name.log"; return 1; }
    args=(--model "$m" --shapes "$SHAPES" --seed "$s" --workdir "$W/$p/$name" --protocol "$p" --no-heldout ${STEPS:+--steps $STEPS})
    [ -n "$f" ] && args+=(--fold "$f")
    [ "$m" = esl ] && args+=(${ESL_ARGS:-})
    if [ "$m" = ff_ens ]; then  # the FF network of the same seed and fold: ensembling changes only the drawing
      mkdir -p "$W/$p/$name" && cp -r "$W/$p/ff_s${s}${f:+_f$f}/checkpoints" "$W/$p/$name/" || return 1
    fi
    local t=$(date +%s)
    timeout "${left}s" python3 -m train.lasa_multi "${args[@]}" > "$W/logs/${p}_$name.log" 2>&1
    local rc=$?; echo "== rc $rc, $(( $(date +%s) - t )) s" >> "$W/logs/${p}_$name.log"; return $rc
  }
  job() {  # one line of the plan; "ffpair": FF, then FF + Ens from its checkpoints
    if [ "$2" = ffpair ]; then one "$1" ff "${@:3}" && one "$1" ff_ens "${@:3}"; else one "$@"; fi
  }
  export -f one job

  gather() {
    for p in ${PROTOCOLS//,/ }; do
      python3 -m eval.table_multi --gather "$W/$p" --json "$OUT/$p.json" > /dev/null 2> "$W/gather_$p.err"
    done
    local files; files=$(ls "$OUT/heldout.json" "$OUT/train.json" 2> /dev/null)
    { [ -n "$files" ] && python3 -m eval.table_multi --data $files 2>&1
      echo; echo "wall $(( $(date +%s) - T0 )) s"; } > "$OUT/table.md.tmp" && mv "$OUT/table.md.tmp" "$OUT/table.md"
    tail -n 4 "$W"/logs/*.log > "$OUT/log.txt" 2>/dev/null
    rm -rf "$W/progress"
    for d in "$W"/heldout/*/ "$W"/train/*/; do  # what a later call needs to resume each run's choices
      [ -f "$d/config.json" ] || continue
      local to="$W/progress/$(basename "$(dirname "$d")")/$(basename "$d")"; mkdir -p "$to"
      cp "$d"/config.json "$d"/choices*.json "$d"/warm_start.json "$to"/ 2>/dev/null
    done
    [ -d "$W/progress" ] && tar -czf "$OUT/progress.tgz.tmp" -C "$W/progress" . && mv "$OUT/progress.tgz.tmp" "$OUT/progress.tgz"
  }
  ( while sleep 20; do gather; done ) & GATHERER=$!

  {  # the bar's runs first (held-out ESL, FF), then the paper's protocol for the first seed, held-out ESN, the rest
    for m in esl ffpair; do for f in ${FOLDS//,/ }; do echo "heldout $m 0 $f"; done; done
    for m in esl ffpair; do echo "train $m ${SEEDS%%,*}"; done
    for f in ${FOLDS//,/ }; do echo "heldout esn 0 $f"; done
    echo "train esn ${SEEDS%%,*}"
    for s in $(echo "${SEEDS#*,}" | tr , ' '); do [ "$s" = "$SEEDS" ] || for m in esl ffpair esn; do echo "train $m $s"; done; done
  } | grep -E "^(${PROTOCOLS//,/|}) (${MODELS//,/|}) " > "$W/plan.txt"
  xargs -P "${JOBS:-10}" -L 1 bash -c 'job "$@"' _ < "$W/plan.txt"
  kill $GATHERER 2>/dev/null; wait $GATHERER 2>/dev/null
  gather
  cat "$OUT/table.md"
}

for s in "$@"; do
  case "$s" in sweep) ( sweep ) ;; multitask) ( multitask ) ;; esac
done
