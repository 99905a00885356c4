#!/usr/bin/env bash
# Fresh machine -> venv -> the main job on a small CPU default (offline).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
if [ ! -x .venv/bin/python ]; then python3.11 -m venv .venv; fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[dev]"
WORKDIR="${1:-runs/demo}"
.venv/bin/python -m eval.dataset --out "$WORKDIR/dataset"
.venv/bin/python -m train.story --workdir "$WORKDIR"
