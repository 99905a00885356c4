#!/usr/bin/env bash
# The end-to-end study of issue 6 in one GPU call (device run: bash bench/gpu_study.sh; carry .whl .gpu).
#
# Process 1 (ESL, seeds $SEEDS in one process, so the seeds share one compile of each program):
#   kinematic ESL on S (LASA only) -> end-to-end fine-tune through MJX + IK + reservoir at joint noise
#   $E2E_NOISE, $E2E_BATCH arms per step on the first $E2E_POINTS pen points, modules $E2E_TRAIN at peak
#   lr $E2E_LR, $E2E_STEPS steps (each seed stops after $E2E_BUDGET s of steps) -> kinematic and end-to-end
#   policies of every seed on the arm, whole 1000-point drawings, the same noise keys for all (paired).
# Process 2 (beside it; mostly host-side compiles): FF, FF + Ens and ESN trained kinematically (seed 0)
#   and evaluated on the arm with the same keys.
# Then both are merged into one sim_eval.json + robustness plot.
# Outputs (flat, into $OUT, at most 8 files: the device returns 8): sim_eval.json, sim_robustness.png,
#   e2e_<seed>.json (sim_metrics of each end-to-end run), esl.log, base.log, timing.txt.
set -u
cd "$(dirname "$0")/.."
source bench/gpu_setup.sh || { echo "wheel install failed"; exit 1; }
OUT="${OUT:-runs/gpu}"; mkdir -p "$OUT"; W=runs/sim_gpu; mkdir -p "$W"
export XLA_PYTHON_CLIENT_PREALLOCATE=false
X="--model-xml $ESL_MJX_WRITER_XML --compilation-cache runs/jaxcache --no-progress"
SEEDS=${SEEDS:-0 1 2}; SEEDS_CSV=$(echo $SEEDS | tr ' ' ',')
NOISE_EVAL=${NOISE_EVAL:-0,0.0025,0.005,0.01,0.02}; REPEATS=${REPEATS:-2}
E2E_NOISE=${E2E_NOISE:-0.005}; E2E_LR=${E2E_LR:-1e-5}; E2E_STEPS=${E2E_STEPS:-30}; E2E_BATCH=${E2E_BATCH:-128}
E2E_POINTS=${E2E_POINTS:-241}; E2E_TRAIN=${E2E_TRAIN:-embed}; E2E_BUDGET=${E2E_BUDGET:-90}
BASELINES=${BASELINES:-ff ff_ens esn}
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  python3 -c "import jax, mujoco, flax, optax; print('jax', jax.__version__, 'mujoco', mujoco.__version__, 'flax', flax.__version__, 'optax', optax.__version__)"
  echo "E2E: noise $E2E_NOISE lr $E2E_LR steps $E2E_STEPS batch $E2E_BATCH points $E2E_POINTS train $E2E_TRAIN budget $E2E_BUDGET s; eval $NOISE_EVAL x $REPEATS"
} > "$OUT/timing.txt"
t0=$SECONDS
runs() { local out=""; for s in $SEEDS; do out="$out $W/$1_$s"; done; echo $out; }
esl() {
  python3 -m train.sim --gpu --shape S --mode kinematic --seed $SEEDS_CSV --workdir "$W/esl_kin_{seed}" --no-arm-eval $X
  echo "kinematic done at $((SECONDS - t0)) s"
  python3 -m train.sim --gpu --shape S --mode end_to_end --seed $SEEDS_CSV --init-run "$W/esl_kin_{seed}" \
    --workdir "$W/esl_e2e_{seed}" --batch $E2E_BATCH --noise $E2E_NOISE --points $E2E_POINTS --train $E2E_TRAIN \
    --lr-peak $E2E_LR --steps $E2E_STEPS --time-budget $E2E_BUDGET --no-arm-eval $X
  echo "end to end done at $((SECONDS - t0)) s"
  python3 -m eval.sim --runs $(runs esl_kin) $(runs esl_e2e) --shape S --noise $NOISE_EVAL --repeats $REPEATS \
    --points 1000 --workdir $W/eval_esl --model-xml "$ESL_MJX_WRITER_XML"
  echo "esl evaluated at $((SECONDS - t0)) s"
}
base() {
  for m in $BASELINES; do
    python3 -m train.sim --gpu --shape S --mode kinematic --model $m --seed 0 --workdir $W/${m}_kin_0 --no-arm-eval $X
  done
  echo "baselines trained at $((SECONDS - t0)) s"
  python3 -m eval.sim --runs $(for m in $BASELINES; do echo $W/${m}_kin_0; done) --shape S --noise $NOISE_EVAL \
    --repeats $REPEATS --points 1000 --workdir $W/eval_base --model-xml "$ESL_MJX_WRITER_XML"
  echo "baselines evaluated at $((SECONDS - t0)) s"
}
esl > "$W/esl.log" 2>&1 &
[ -n "$BASELINES" ] && base > "$W/base.log" 2>&1 &
wait
echo "all done at $((SECONDS - t0)) s" >> "$OUT/timing.txt"
python3 -m eval.sim --merge $W/eval_esl/sim_eval.json $( [ -n "$BASELINES" ] && echo $W/eval_base/sim_eval.json ) \
  --shape S --noise $NOISE_EVAL --workdir "$OUT" >> "$OUT/timing.txt" 2>&1
for s in $SEEDS; do cp $W/esl_e2e_$s/sim_metrics.json "$OUT/e2e_$s.json" 2>/dev/null; done
grep -hv "absl\|warp\|Very slow compile" $W/esl.log > "$OUT/esl.log"
grep -hv "absl\|warp\|Very slow compile" $W/base.log > "$OUT/base.log" 2>/dev/null
grep -h "done at\|evaluated at\|trained at\|step [0-9]*:\|budget\|rror\|σ=" "$OUT/esl.log" "$OUT/base.log" | tail -n 80
cat "$OUT/timing.txt"
