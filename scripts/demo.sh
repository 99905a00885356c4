#!/usr/bin/env bash
# Fresh machine -> venv -> the main job on a small CPU default (offline): the LASA summary, then
# the story (train ESL on S, deploy it on the simulated Panda under joint noise, metrics + mp4).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/venv.sh
WORKDIR="${1:-runs/demo}"
.venv/bin/python -m eval.dataset --out "$WORKDIR/dataset"
.venv/bin/python -m train.story --workdir "$WORKDIR"
