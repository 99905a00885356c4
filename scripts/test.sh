#!/usr/bin/env bash
# Runs the test suite in a project-local venv (created on first use). CI calls exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
if [ ! -x .venv/bin/python ]; then python3.11 -m venv .venv; fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[dev]"
exec .venv/bin/python -m pytest -q -m "not slow" "$@"
