#!/usr/bin/env bash
# Table 1 over models x shapes x seeds, then the table and plots. Usage: scripts/table1.sh [SHAPES...]
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
SHAPES=("${@:-S C L}")
for shape in ${SHAPES[@]}; do for model in esl esn ff ff_ens; do for seed in 0 1 2; do
  .venv/bin/python -m train.lasa --model "$model" --shape "$shape" --seed "$seed" \
    --workdir "runs/table1/${model}_${shape}_${seed}" --no-progress
done; done; done
.venv/bin/python -m eval.table --runs runs/table1/* --out docs/figures | tee runs/table1/table.md
