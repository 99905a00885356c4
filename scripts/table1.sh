#!/usr/bin/env bash
# Table 1: {esl, ff, ff_ens, esn} x shapes x seeds 0 1 2, then the table and plots.
# Usage: [JOBS=2] scripts/table1.sh [SHAPES...]   (default shapes: S C L; JOBS runs in parallel)
# Each run: python -m train.lasa --model M --shape X --seed N --workdir runs/table1/M_X_N (resumes);
# runs that already have metrics.json are skipped (delete it to re-evaluate one).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
SHAPES=("$@"); [ ${#SHAPES[@]} -eq 0 ] && SHAPES=(S C L)
mkdir -p runs/table1
for model in esl ff ff_ens esn; do for shape in "${SHAPES[@]}"; do for seed in 0 1 2; do
  [ -f runs/table1/${model}_${shape}_${seed}/metrics.json ] || echo "$model $shape $seed"
done; done; done | xargs -P "${JOBS:-1}" -L 1 sh -c \
  '.venv/bin/python -m train.lasa --model $0 --shape $1 --seed $2 --workdir runs/table1/$0_$1_$2 --no-progress \
     > runs/table1/$0_$1_$2.log 2>&1 && tail -n 1 runs/table1/$0_$1_$2.log'
.venv/bin/python -m eval.table --runs runs/table1/*_*_[0-9] --out docs/figures | tee runs/table1/table.md
