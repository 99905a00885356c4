#!/usr/bin/env bash
# Table 1: {esl, ff, ff_ens, esn} x shapes x seeds 0 1 2, then the table and plots.
# Usage: [JOBS=2] [RUNS=runs/table1] [SEEDS="0 1 2"] scripts/table1.sh [SHAPES...]   (default shapes: S C L; JOBS in parallel)
#        scripts/table1.sh all      (all 30 LASA shapes into runs/table30, one row per shape)
# Each run: python -m train.lasa --model M --shape X --seed N --workdir $RUNS/M_X_N (resumes);
# runs that already have metrics.json are skipped (delete it to re-evaluate one).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
SHAPES=("$@"); [ ${#SHAPES[@]} -eq 0 ] && SHAPES=(S C L)
TABLE=(); RUNS=${RUNS:-runs/table1}
if [ "${SHAPES[*]}" = all ]; then
  mapfile -t SHAPES < <(.venv/bin/python -c "from esl_mjx.data.lasa import SHAPES; print('\n'.join(SHAPES))")
  RUNS=${RUNS/%table1/table30}; TABLE=(--per-shape)
fi
mkdir -p "$RUNS"; export RUNS
for seed in ${SEEDS:-0 1 2}; do for model in esl ff ff_ens esn; do for shape in "${SHAPES[@]}"; do
  [ -f $RUNS/${model}_${shape}_${seed}/metrics.json ] || echo "$model $shape $seed"
done; done; done | xargs -P "${JOBS:-1}" -L 1 sh -c \
  '.venv/bin/python -m train.lasa --model $0 --shape $1 --seed $2 --workdir $RUNS/$0_$1_$2 --no-progress \
     > $RUNS/$0_$1_$2.log 2>&1 && tail -n 1 $RUNS/$0_$1_$2.log'
.venv/bin/python -m eval.table --runs "$RUNS"/*_*_[0-9] --out docs/figures "${TABLE[@]}" | tee "$RUNS/table.md"
