#!/usr/bin/env bash
# Runs the test suite in a project-local venv (created on first use). CI calls exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/venv.sh
exec .venv/bin/python -m pytest -q -m "not slow" --durations=15 "$@"
