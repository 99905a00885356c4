# Sourced by demo.sh and test.sh: the project-local venv, created on first use, with the
# project and its dev extras installed (editable). Offline except for the package index.
source scripts/env.sh
if [ ! -x .venv/bin/python ]; then python3.11 -m venv .venv; fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[dev]"
