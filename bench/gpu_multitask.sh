#!/usr/bin/env bash
# One lent-GPU call (<= 9.5 min, 1 GPU, 16 cores): Table 2's models on the paper's letters on both protocols.
#   ESL = ridge warm start (reservoir values and λ by inner folds) + BPTT (linear path frozen, recipe chosen on a
#   validation demo);
#   its metrics also score its own warm start on the same demos (the "ESL warm start" row); ESN (λ by inner
#   folds, reservoir too); FF; FF + Ens (FF's network, its checkpoints copied). Order: held out (7 folds, seed 0) ESL, FF then FF + Ens;
#   the paper's protocol ESL, FF (+ Ens) of the first seed; held-out ESN; the first seed's ESN; the other seeds
#   (ESL, FF (+ Ens), ESN each). $JOBS train.lasa_multi processes
#   share the GPU; every 20 s the finished runs are gathered into $OUT/heldout.json and $OUT/train.json (a call
#   cut at its limit still returns them) and Table 2 on both protocols into $OUT/table.md.
#   carry: [".whl"]    env: JOBS (10), SEEDS (0,1,2), FOLDS (0..6), SHAPES (paper, or all), LIMIT (s of jobs, 530),
#   PROTOCOLS (heldout,train: which of the plan's lines run; "train" alone for a second call of more seeds),
#   MEM (GPU memory fraction per process, 0.08), PRECISION (jax_default_matmul_precision, highest),
#   STEPS (every run's --steps: a smoke test only; unset: each model's default),
#   MODELS (which of esl, ffpair, esn the plan holds; default all three), THREADS (host BLAS threads per process, 2),
#   RESUME (an earlier call's $OUT/progress.tgz, or a folder it was unpacked into, carried: each run's config and
#   the choices it had finished, choices_progress.json, so a run cut at a call's limit goes on from its last
#   finished stage).
#   ESL_ARGS (more train.lasa_multi arguments of the ESL runs, e.g. "--refit-every 100"), W (work folder).
#   Every gather also packs those small files of each run, <protocol>/<run>/, into $OUT/progress.tgz (one file:
#   the device returns no file more than two folders below $OUT). One call of the default plan finished
#   FF only: every multi-task ESL fold needs more than the call (its 12 inner ridge fits took the 527 s on an H200
#   with 10 processes), so spend calls on it alone, e.g. MODELS=esl FOLDS=0,1,2 JOBS=3 PROTOCOLS=heldout.
set -uo pipefail
T0=$(date +%s)
source bench/gpu_setup.sh || exit 1
export XLA_PYTHON_CLIENT_PREALLOCATE=false XLA_PYTHON_CLIENT_MEM_FRACTION=${MEM:-0.08}
# the float64 ridge Gram matrices and solves run on the host, per process: JOBS x THREADS <= the 16 cores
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
