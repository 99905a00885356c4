#!/usr/bin/env bash
# The end-to-end study of issue 6 in one GPU call (device run: bash bench/gpu_study.sh; carry .whl .gpu):
#   per ESL seed (0, 1, 2, in parallel): kinematic training, then end-to-end fine-tunes through MJX + IK
#   at joint noise $E2E_NOISE, one per learning rate in $E2E_LRS (parallel), stopped at a common
#   deadline; FF / FF + Ens / ESN kinematic in one more process; then every run on the arm under joint
#   noise 0 ... 0.05 rad. The processes are launch-bound (a 1000-point drawing is 5040 sequential
#   mjx steps), so they share the one GPU; no memory is preallocated.
# Outputs (flat, into $OUT): sim_eval*.json, sim_robustness.png, e2e_<seed>_<lr>.json, logs, timing.txt.
set -u
cd "$(dirname "$0")/.."
T_START=$(date +%s)
source bench/gpu_setup.sh || { echo "wheel install failed"; exit 1; }
OUT="${OUT:-runs/gpu}"; mkdir -p "$OUT"; W=runs/sim_gpu; mkdir -p "$W"
export XLA_PYTHON_CLIENT_PREALLOCATE=false
X="--model-xml $ESL_MJX_WRITER_XML --compilation-cache runs/jaxcache --no-progress"
NOISE_EVAL=0,0.005,0.01,0.02,0.05
E2E_NOISE=${E2E_NOISE:-0.01}; E2E_LRS=${E2E_LRS:-1e-7 1e-6}; E2E_STEPS=${E2E_STEPS:-40}; E2E_BATCH=${E2E_BATCH:-32}
DEADLINE=$((T_START + ${E2E_UNTIL:-380}))  # no end-to-end step starts after this (then: evaluation)
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/timing.txt"
python3 -c "import jax, mujoco, flax, optax; print('jax', jax.__version__, 'mujoco', mujoco.__version__, 'flax', flax.__version__, 'optax', optax.__version__)" | tee -a "$OUT/timing.txt"
t0=$SECONDS
esl_seed() {
  local s=$1
  python3 -m train.sim --gpu --shape S --mode kinematic --seed $s --workdir $W/esl_kin_$s --no-arm-eval $X
  echo "seed $s kinematic at $((SECONDS - t0)) s"
  for lr in $E2E_LRS; do
    ( python3 -m train.sim --gpu --shape S --mode end_to_end --seed $s --init-run $W/esl_kin_$s \
        --workdir $W/esl_e2e_${s}_lr$lr --batch $E2E_BATCH --noise "$E2E_NOISE" --lr-peak $lr --steps $E2E_STEPS \
        --deadline $DEADLINE --no-arm-eval $X
      echo "seed $s lr $lr end to end at $((SECONDS - t0)) s"
      cp $W/esl_e2e_${s}_lr$lr/sim_metrics.json "$OUT/e2e_${s}_lr$lr.json" ) &
  done
  wait
}
baselines() {
  for m in ff ff_ens esn; do
    python3 -m train.sim --gpu --shape S --mode kinematic --model $m --seed 0 --workdir $W/${m}_kin_0 --no-arm-eval $X
  done
  echo "baselines trained at $((SECONDS - t0)) s"
  python3 -m eval.sim --runs $W/ff_kin_0 $W/ff_ens_kin_0 $W/esn_kin_0 --shape S --noise $NOISE_EVAL --repeats 2 \
    --points 1000 --workdir $W/eval_base --model-xml "$ESL_MJX_WRITER_XML"
  echo "baselines evaluated at $((SECONDS - t0)) s"
}
for s in 0 1 2; do esl_seed $s > "$OUT/esl_$s.log" 2>&1 & done
baselines > "$OUT/baselines.log" 2>&1 &
wait
echo "training done at $((SECONDS - t0)) s" | tee -a "$OUT/timing.txt"
python3 -m eval.sim --runs $W/esl_kin_{0,1,2} $W/esl_e2e_* --shape S --noise $NOISE_EVAL --repeats 2 \
  --points 1000 --workdir $W/eval_esl --model-xml "$ESL_MJX_WRITER_XML" > "$OUT/eval_esl.log" 2>&1
echo "ESL evaluated at $((SECONDS - t0)) s" | tee -a "$OUT/timing.txt"
cp $W/eval_esl/sim_eval.json "$OUT/sim_eval_esl.json" 2>/dev/null
cp $W/eval_base/sim_eval.json "$OUT/sim_eval_base.json" 2>/dev/null
tail -n 12 "$OUT/eval_esl.log"; grep -h "Fréchet\|σ=" "$OUT/baselines.log" | tail -n 4
grep -h "seed\|deadline\|rror" "$OUT"/esl_*.log | tail -n 30
echo "total $((SECONDS - t0)) s" | tee -a "$OUT/timing.txt"
