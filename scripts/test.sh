#!/usr/bin/env bash
# Runs the test suite in a project-local venv (created on first use). CI calls exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/venv.sh
# Two workers, one test file each at a time (module fixtures stay in one process): most of the suite
# is XLA compilation, one core per compile. PYTEST_WORKERS=0 runs it in this process.
exec .venv/bin/python -m pytest -q -m "not slow" -n "${PYTEST_WORKERS:-2}" --dist loadfile --durations=15 "$@"
