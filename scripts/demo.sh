#!/usr/bin/env bash
# Fresh machine -> venv -> the main job on a small CPU default (offline): the story (train ESL on
# S, deploy it on the simulated Panda under joint noise, metrics + mp4), then the LASA summary.
# The story goes first: it checks that Menagerie's Panda is there (MENAGERIE_ROOT) before it
# writes or trains anything, so a machine without the model stops here with nothing written.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/venv.sh
WORKDIR="${1:-runs/demo}"
.venv/bin/python -m train.story --workdir "$WORKDIR"
.venv/bin/python -m eval.dataset --out "$WORKDIR/dataset"
