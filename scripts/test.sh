#!/usr/bin/env bash
# Runs the test suite in a project-local venv (created on first use). CI calls exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/venv.sh
# One persistent XLA compilation cache per run, shared by both workers and every CLI subprocess the
# tests start (env vars reach them all): the same programs compile once a run, not once a process.
# Fresh each run and removed at exit, so no state carries from one run to the next. A CLI's own
# --compilation-cache still wins (jax.config.update). JAX_COMPILATION_CACHE_DIR=... set by the caller
# keeps that directory (and its contents) instead.
if [ -z "${JAX_COMPILATION_CACHE_DIR:-}" ]; then
  JAX_COMPILATION_CACHE_DIR="$(mktemp -d "${TMPDIR:-/tmp}/esl_mjx_test_xla_cache.XXXXXX")"
  trap 'rm -rf "$JAX_COMPILATION_CACHE_DIR"' EXIT
fi
export JAX_COMPILATION_CACHE_DIR
export JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="${JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS:-0}"
export JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="${JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES:-0}"
# Two workers, one test file each at a time (module fixtures stay in one process): most of the suite
# is XLA compilation, one core per compile. PYTEST_WORKERS=0 runs it in this process.
.venv/bin/python -m pytest -q -m "not slow" -n "${PYTEST_WORKERS:-2}" --dist loadfile --durations=15 "$@"
