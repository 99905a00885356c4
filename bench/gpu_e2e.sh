#!/usr/bin/env bash
# The end-to-end study on the GPU, one seed (called by bench/gpu_all.sh; OUT is its first argument):
# kinematic ESL on S -> fine-tuned end to end through MJX + IK at joint noise 0.01 rad -> both
# evaluated on the arm under joint noise. Key files are copied flat into OUT (the device returns 8).
set -u
OUT=$1; W=runs/sim_gpu; mkdir -p "$W"
X="--model-xml $ESL_MJX_WRITER_XML --compilation-cache runs/jaxcache --no-progress"
STEPS=${E2E_STEPS:-8}
t0=$SECONDS
python3 -m train.sim --gpu --shape S --mode kinematic --seed 0 --workdir $W/esl_kin_0 --no-arm-eval $X
echo "kinematic done in $((SECONDS - t0)) s"
python3 -m train.sim --gpu --shape S --mode end_to_end --seed 0 --init-run $W/esl_kin_0 --workdir $W/esl_e2e_0 \
  --batch 64 --noise 0.01 --steps "$STEPS" --no-arm-eval $X
echo "end_to_end done in $((SECONDS - t0)) s"
python3 -m eval.sim --runs $W/esl_kin_0 $W/esl_e2e_0 --shape S --noise 0,0.01,0.02 --repeats 2 --points 1000 \
  --workdir $W/eval --model-xml "$ESL_MJX_WRITER_XML"
echo "eval done in $((SECONDS - t0)) s"
cp $W/eval/sim_eval.json $W/eval/*.png "$OUT"/ 2>/dev/null
cp $W/esl_e2e_0/metrics.json "$OUT"/e2e_sim_metrics.json 2>/dev/null
