#!/usr/bin/env bash
# The end-to-end study of issue 6 in one GPU call (device run: bash bench/gpu_study.sh; carry .whl .gpu):
#   per ESL seed (0, 1, 2, in parallel processes): kinematic training, then an end-to-end fine-tune
#   through MJX + IK at joint noise $E2E_NOISE (batch $E2E_BATCH, whole 1000-point drawings, peak lr
#   $E2E_LR) until a common deadline; then the kinematic and end-to-end policies of every seed on the
#   arm under joint noise. The processes are launch-bound (a drawing is 5040 sequential mjx steps), so
#   they share the one GPU; no memory is preallocated. (FF / FF + Ens / ESN on the arm: bench/gpu_e2e.sh.)
# Outputs (flat, into $OUT, 8 files): sim_eval_<seed>.json, e2e_<seed>.json, esl.log, timing.txt.
set -u
cd "$(dirname "$0")/.."
T_START=$(date +%s)
source bench/gpu_setup.sh || { echo "wheel install failed"; exit 1; }
OUT="${OUT:-runs/gpu}"; mkdir -p "$OUT"; W=runs/sim_gpu; mkdir -p "$W"
export XLA_PYTHON_CLIENT_PREALLOCATE=false
X="--model-xml $ESL_MJX_WRITER_XML --compilation-cache runs/jaxcache --no-progress"
NOISE_EVAL=${NOISE_EVAL:-0,0.005,0.01,0.02}
E2E_NOISE=${E2E_NOISE:-0.01}; E2E_LR=${E2E_LR:-1e-6}; E2E_STEPS=${E2E_STEPS:-40}; E2E_BATCH=${E2E_BATCH:-64}
DEADLINE=$((T_START + ${E2E_UNTIL:-380}))  # no end-to-end step starts after this (then: evaluation)
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  python3 -c "import jax, mujoco, flax, optax; print('jax', jax.__version__, 'mujoco', mujoco.__version__, 'flax', flax.__version__, 'optax', optax.__version__)"
} > "$OUT/timing.txt"
t0=$SECONDS
esl_seed() {
  local s=$1
  python3 -m train.sim --gpu --shape S --mode kinematic --seed $s --workdir $W/esl_kin_$s --no-arm-eval $X
  echo "seed $s kinematic at $((SECONDS - t0)) s"
  python3 -m train.sim --gpu --shape S --mode end_to_end --seed $s --init-run $W/esl_kin_$s --workdir $W/esl_e2e_$s \
    --batch $E2E_BATCH --noise "$E2E_NOISE" --lr-peak $E2E_LR --steps $E2E_STEPS --deadline $DEADLINE --no-arm-eval $X
  echo "seed $s end to end at $((SECONDS - t0)) s"
  cp $W/esl_e2e_$s/sim_metrics.json "$OUT/e2e_$s.json"
  # same noise keys for both policies of the seed (eval.sim's --seed 0): a paired comparison
  python3 -m eval.sim --runs $W/esl_kin_$s $W/esl_e2e_$s --shape S --noise $NOISE_EVAL --repeats 2 \
    --points 1000 --workdir $W/eval_$s --model-xml "$ESL_MJX_WRITER_XML"
  echo "seed $s evaluated at $((SECONDS - t0)) s"
  cp $W/eval_$s/sim_eval.json "$OUT/sim_eval_$s.json"
}
for s in ${SEEDS:-0 1 2}; do esl_seed $s > "$W/esl_$s.log" 2>&1 & done
wait
echo "all done at $((SECONDS - t0)) s" >> "$OUT/timing.txt"
grep -hv "absl\|warp" $W/esl_*.log > "$OUT/esl.log"
grep -h "kinematic at\|end to end at\|evaluated at\|step [0-9]*:\|deadline\|rror\|σ=" "$OUT/esl.log" | tail -n 60
