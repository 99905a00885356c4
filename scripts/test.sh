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
# Two passes: the files marked compile_bound (MJX programs, multi-task selections: compilation
# dominates) with XLA's CPU backend at -O0, which compiles them faster, then the rest at the default
# level, where -O0's slower code costs more than it saves (docs/benchmarks.md, "The test suite").
# Arguments (test files, -k) go to both passes; a pass they leave empty is not a failure.
run() {
  .venv/bin/python -m pytest -q -n "${PYTEST_WORKERS:-2}" --dist loadfile --durations=15 "$@"
  local rc=$?
  return $(( rc == 5 ? 0 : rc ))  # 5: no test collected
}
set +e
XLA_FLAGS="${XLA_FLAGS:-} --xla_backend_optimization_level=0" run -m "compile_bound and not slow" "$@"; first=$?
run -m "not compile_bound and not slow" "$@"; second=$?
exit $(( first != 0 ? first : second ))
