#!/usr/bin/env bash
# The study of issue 19 (items 3, 4) in ONE GPU call (<= 9.5 min): bash bench/gpu_sim_study.sh
#   device run: carry [".whl", ".gpu"] (see bench/gpu_sim.sh for how they are made), timeout 590 s.
#   CPU dry run of every step at toy sizes (2 seeds, 49 points, 1-2 steps; 26 min on 2 shared cores, the
#   real MJX writer compiling 8 programs; TINY keeps the runs in $W, default runs/sim_study):
#     source .venv/bin/activate && source scripts/env.sh && TINY=1 OUT=/tmp/study_tiny bash bench/gpu_sim_study.sh
#
# One chain per seed ($SEEDS, in parallel; each holds out demo $FOLD of $SHAPE and trains only on the other six):
#   kinematic ESL on LASA (train.sim_study) -> in the background, the end-to-end fine-tune through MJX + IK +
#   reservoir (train.sim --init-run, as bench/gpu_study.sh: joint noise $E2E_NOISE, $E2E_BATCH arms on random
#   $E2E_POINTS-point segments, modules $E2E_TRAIN at peak lr $E2E_LR, parameters kept on a fixed validation
#   batch of $E2E_SELECT arms of the training demos, no step started after $E2E_UNTIL s); meanwhile FF and
#   FF + Ens on LASA, the feedback error $E2E_NOISE causes the kinematic ESL on the arm (measured on $MATCH_ARMS
#   arms of the training demos), and kinematic / FF / FF + Ens on the held-out demo -> once the fine-tune
#   stops: noise_control (the kinematic recipe with the measured feedback noise, as many LASA steps as the
#   kinematic ESL's plus the fine-tune's sim steps) -> end_to_end and noise_control on the held-out demo.
#   Every evaluation: sigma $SIGMAS, $REPEATS noise draws of the held-out demo, $POINTS pen points, the noise
#   keys of the seed for every label (eval.sim_study).
# Into $OUT as it goes (the device returns what is there after a timeout), 5 files: study.json (merged after
# every evaluation; complete at the end), results_sim.md (the report), log.txt, timing.txt, runs.tgz (each
# seed's end-to-end train_history.json + metrics.json and noise_control's noise_match.json + metrics.json).
set -u
cd "$(dirname "$0")/.."
T_START=$(date +%s)
TINY=${TINY:-0}
if [ "$TINY" = 1 ]; then  # this machine's venv, Menagerie or .gpu/writer.xml; toy sizes below
  PY=${PY:-python}
  [ -f .gpu/writer.xml ] && export ESL_MJX_WRITER_XML=$(pwd)/.gpu/writer.xml
  export PYTHONUNBUFFERED=1
  : "${SEEDS:=0 1}" "${REPEATS:=2}" "${POINTS:=49}" "${LASA_STEPS:=2}" "${E2E_STEPS:=1}" "${E2E_BATCH:=2}"
  : "${E2E_POINTS:=49}" "${E2E_SELECT:=2}" "${MATCH_ARMS:=2}" "${MATCH_POINTS:=49}" "${E2E_UNTIL:=100000}"
  : "${RESAMPLES:=200}"
else
  PY=${PY:-python3}
  source bench/gpu_setup.sh || { echo "wheel install failed"; exit 1; }
  export XLA_PYTHON_CLIENT_PREALLOCATE=false  # many processes share the one GPU
fi
SHAPE=${SHAPE:-S}; FOLD=${FOLD:-0}; SEEDS=${SEEDS:-0 1 2 3 4}
SIGMAS=${SIGMAS:-0,0.0025,0.005,0.01,0.02}; REPEATS=${REPEATS:-8}; POINTS=${POINTS:-1000}
E2E_NOISE=${E2E_NOISE:-0.01}; E2E_LR=${E2E_LR:-1e-5}; E2E_STEPS=${E2E_STEPS:-40}; E2E_BATCH=${E2E_BATCH:-64}
E2E_POINTS=${E2E_POINTS:-241}; E2E_TRAIN=${E2E_TRAIN:-embed}; E2E_SELECT=${E2E_SELECT:-64}
MATCH_ARMS=${MATCH_ARMS:-12}; MATCH_POINTS=${MATCH_POINTS:-1000}; RESAMPLES=${RESAMPLES:-10000}
DEADLINE=$((T_START + ${E2E_UNTIL:-380}))  # no end-to-end step starts after this; then the control and evaluation
OUT="${OUT:-runs/gpu_sim_study}"; W=${W:-runs/sim_study}
mkdir -p "$OUT" "$W/study" "$W/jaxcache"
rm -f "$W"/study/*.json  # this call's evaluations only (the runs themselves resume)
XML="${ESL_MJX_WRITER_XML:+--model-xml $ESL_MJX_WRITER_XML}"
CACHE="--compilation-cache $W/jaxcache"
LS="${LASA_STEPS:+--steps $LASA_STEPS}"
EV="--sigma $SIGMAS --repeats $REPEATS --points $POINTS $XML $CACHE"
{ command -v nvidia-smi > /dev/null && nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  $PY -c "import jax, mujoco; print('jax', jax.__version__, 'mujoco', mujoco.__version__, jax.devices())"
  echo "TINY=$TINY seeds $SEEDS shape $SHAPE fold $FOLD; e2e: noise $E2E_NOISE lr $E2E_LR steps <= $E2E_STEPS" \
       "batch $E2E_BATCH segments of $E2E_POINTS train $E2E_TRAIN select $E2E_SELECT until +$((DEADLINE - T_START)) s;" \
       "match: $MATCH_ARMS arms x $MATCH_POINTS points; eval sigma $SIGMAS x $REPEATS, $POINTS points"
} > "$OUT/timing.txt" 2>&1
log() { grep --line-buffered -v "absl\|warp\|Very slow compile\|cuda_timer" | sed -u "s/^/[$1] /" >> "$OUT/log.txt"; }
at() { echo "$1 at $(( $(date +%s) - T_START )) s"; }
merge() {  # every evaluation so far -> $OUT/study.json (each merge writes the union; the last one is complete)
  local files=("$W"/study/*.json)
  [ -e "${files[0]}" ] && $PY -m eval.sim_study --merge "${files[@]}" --out "$OUT/study.json"
}
chain() {
  local s=$1 k=$W/kin_$s e=$W/e2e_$s n=$W/nc_$s
  $PY -m train.sim_study --label kinematic --shape $SHAPE --seed $s --fold $FOLD --workdir $k $LS $CACHE --no-progress \
    || { echo "FAILED kinematic"; return 1; }
  at "kinematic done"
  { $PY -m train.sim --gpu --shape $SHAPE --mode end_to_end --seed $s --init-run $k --workdir $e --batch $E2E_BATCH \
      --noise $E2E_NOISE --points $E2E_POINTS --segments --train $E2E_TRAIN --lr-peak $E2E_LR --steps $E2E_STEPS \
      --select-batch $E2E_SELECT --deadline $DEADLINE --no-arm-eval $XML $CACHE --no-progress || echo "FAILED end to end"
    at "end to end done"; } &
  local e2e_pid=$!
  for m in ff ff_ens; do
    $PY -m train.sim_study --label $m --shape $SHAPE --seed $s --fold $FOLD --workdir $W/${m}_$s $LS $CACHE \
      --no-progress || echo "FAILED $m"
  done
  at "ff, ff_ens done"
  $PY -m train.sim_study --label noise_control --kinematic $k --workdir $n --noise $E2E_NOISE --arms $MATCH_ARMS \
    --points $MATCH_POINTS $XML $CACHE || echo "FAILED noise measurement"
  at "noise measured"
  $PY -m eval.sim_study --runs $k $W/ff_$s $W/ff_ens_$s --out $W/study/lasa_$s.json $EV && merge
  at "kinematic, ff, ff_ens evaluated"
  wait $e2e_pid
  $PY -m train.sim_study --label noise_control --kinematic $k --end-to-end $e --workdir $n --arms $MATCH_ARMS \
    --points $MATCH_POINTS $XML $CACHE --no-progress || echo "FAILED noise_control"
  at "noise_control done"
  $PY -m eval.sim_study --runs $e $n --out $W/study/sim_$s.json $EV && merge
  at "end_to_end, noise_control evaluated"
}
for s in $SEEDS; do chain $s 2>&1 | log "s$s" & done
wait
merge >> "$OUT/log.txt" 2>&1
[ -f "$OUT/study.json" ] && $PY -m eval.sim_study --report "$OUT/study.json" --out "$OUT/results_sim.md" \
  --resamples $RESAMPLES > /dev/null 2>> "$OUT/log.txt"
( cd "$W" && tar czf - e2e_*/train_history.json e2e_*/metrics.json nc_*/noise_match.json nc_*/metrics.json \
  2> /dev/null ) > "$OUT/runs.tgz"
echo "all done at $(( $(date +%s) - T_START )) s" >> "$OUT/timing.txt"
grep -h "done at\|evaluated at\|measured at\|FAILED\|rror\|deadline\|records\|input_noise" "$OUT/log.txt" | tail -n 60
[ -f "$OUT/results_sim.md" ] && cat "$OUT/results_sim.md"
exit 0
