#!/usr/bin/env bash
# The end-to-end study of issue 6 on this machine's CPU (bash bench/cpu_study.sh), the same
# pipeline as bench/gpu_study.sh at a CPU's scale, seeds one after another:
#   kinematic ESL on S (LASA only) -> end-to-end fine-tune through MJX + IK + reservoir at joint noise
#   $E2E_NOISE, $E2E_BATCH arms per step on random $E2E_POINTS-point segments (--segments), modules
#   $E2E_TRAIN at peak lr $E2E_LR for $E2E_STEPS steps -> both policies of the seed on the arm (whole
#   1000-point drawings, $REPEATS noise draws per demo and sigma, the same noise keys for both).
# Results: $W/eval/sim_eval.json (each model's seeds pooled, per-seed means beside) and the robustness PNG.
set -eu
cd "$(dirname "$0")/.."
source scripts/env.sh
PY=${PY:-.venv/bin/python}; export PYTHONUNBUFFERED=1
W=${W:-runs/sim_cpu}; mkdir -p "$W"
SEEDS=${SEEDS:-0 1 2}
NOISE_EVAL=${NOISE_EVAL:-0,0.005,0.01}; REPEATS=${REPEATS:-8}
E2E_NOISE=${E2E_NOISE:-0.01}; E2E_LR=${E2E_LR:-1e-5}; E2E_STEPS=${E2E_STEPS:-64}; E2E_BATCH=${E2E_BATCH:-8}
E2E_POINTS=${E2E_POINTS:-193}; E2E_TRAIN=${E2E_TRAIN:-embed}; E2E_SELECT=${E2E_SELECT:-0}
T0=$(date +%s)
echo "e2e: noise $E2E_NOISE lr $E2E_LR steps $E2E_STEPS batch $E2E_BATCH segments of $E2E_POINTS train $E2E_TRAIN; eval sigma $NOISE_EVAL x $REPEATS per demo" | tee "$W/timing.txt"
KIN=(); E2E=()
for s in $SEEDS; do
  $PY -m train.sim --shape S --mode kinematic --seed $s --workdir $W/esl_kin_$s --no-arm-eval --no-progress
  $PY -m train.sim --shape S --mode end_to_end --seed $s --init-run $W/esl_kin_$s --workdir $W/esl_e2e_$s \
    --batch $E2E_BATCH --noise $E2E_NOISE --points $E2E_POINTS --segments --train $E2E_TRAIN --lr-peak $E2E_LR \
    --steps $E2E_STEPS --select-batch $E2E_SELECT --no-arm-eval --no-progress
  echo "seed $s trained at $(( $(date +%s) - T0 )) s" | tee -a "$W/timing.txt"
  KIN+=("$W/esl_kin_$s"); E2E+=("$W/esl_e2e_$s")
done
# One evaluation of every policy (one compile; each label pools its seeds' arms).
$PY -m eval.sim --runs "${KIN[@]}" "${E2E[@]}" --shape S --noise $NOISE_EVAL --repeats $REPEATS --points 1000 \
  --workdir $W/eval
echo "evaluated at $(( $(date +%s) - T0 )) s" | tee -a "$W/timing.txt"
