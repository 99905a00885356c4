#!/usr/bin/env bash
# One lent-GPU call for issue 18: the BPTT variants on S, C, L (7 folds) beside the held-out
# sweep of the other 27 shapes (esl_cv, esn_cv, ff, ff_ens; 7 folds; seed 0; --light-eval),
# two train.sweep pools sharing the GPU, each cut at its time limit (summaries kept as they grow).
set -uo pipefail
export ESL_MATVEC=gather
( VARIANTS=esl_bptt_mix,esl_bptt SHAPES=S,C,L FOLDS=0,1,2,3,4,5,6 JOBS=6 NAME=bptt \
  timeout "${T_BPTT:-420}" bash bench/gpu_sweep.sh ) > /dev/null 2>&1 &
( VARIANTS=esl_cv,esn_cv,ff,ff_ens SHAPES="${SHAPES27}" FOLDS=0,1,2,3,4,5,6 JOBS=10 LIGHT=1 NAME=shapes \
  timeout "${T_SHAPES:-520}" bash bench/gpu_sweep.sh ) > /dev/null 2>&1 &
wait
