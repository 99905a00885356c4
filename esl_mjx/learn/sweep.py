"""Many single-task runs from one command: named configs, each its own resumable run directory,
run by a pool of worker processes, their metrics gathered into one ``summary.json``.

A sweep is how a protocol is reported (every model × shape × fold × seed) and how a
hyperparameter is chosen on validation folds; each run is :func:`~esl_mjx.learn.pipeline.train_and_evaluate`
in ``workdir/<name>``, so an interrupted sweep resumes: finished runs (a ``metrics.json`` newer
than their ``config.json``) are read back, not retrained.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import pathlib
import signal
import sys
import time
from typing import Any

from esl_mjx.learn.config import RunConfig
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.run_dir import CONFIG, METRICS, read_json

__all__ = ["SUMMARY_KEYS", "run_one", "summarise", "run_sweep"]

# What summary.json keeps of each run's metrics.json (the per-run files keep everything).
SUMMARY_KEYS = ("model", "shape", "seed", "protocol", "fold", "frechet_mean", "frechet_per_demo",
                "training_demos_frechet_mean", "warm_start_frechet", "warm_start_heldout_frechet", "warm_start_ridge",
                "jerk_mean", "dtw_velocity_mean", "noise_sweep", "start_perturbation", "convergence", "steps",
                "clipped_steps", "train_seconds", "latency_ms", "device", "bptt", "push")


def _done(wd: pathlib.Path) -> bool:
    m, c = wd / METRICS, wd / CONFIG
    return m.is_file() and c.is_file() and m.stat().st_mtime >= c.stat().st_mtime


def run_one(cfg: RunConfig, wd: str | os.PathLike) -> dict[str, Any]:
    """One run (or its finished metrics), reduced to :data:`SUMMARY_KEYS`."""
    wd = pathlib.Path(wd)
    if _done(wd):
        m = read_json(wd / METRICS)
    else:
        from esl_mjx.learn.pipeline import train_and_evaluate

        m = train_and_evaluate(cfg, wd, progress=False)
    return summarise(m)


def summarise(metrics: dict[str, Any]) -> dict[str, Any]:
    """A run's ``metrics.json`` reduced to :data:`SUMMARY_KEYS` (the convergence probe without its per-demo lists)."""
    conv = metrics.get("convergence") or {}
    return {k: metrics.get(k) for k in SUMMARY_KEYS} | {"convergence": {k: v for k, v in conv.items()
                                                                         if "per_demo" not in k}}


def run_sweep(runs: dict[str, RunConfig], workdir: str | os.PathLike, jobs: int = 1,
              log=lambda s: print(s, file=sys.stderr, flush=True)) -> dict[str, dict[str, Any]]:
    """Runs every ``{name: config}`` in ``workdir/<name>`` with ``jobs`` processes; writes
    ``workdir/summary.json`` ({name: summary}) after each finished run; returns it."""
    workdir = pathlib.Path(workdir)
    results: dict[str, dict[str, Any]] = {}
    t0 = time.time()

    def record(name, summary):
        results[name] = summary
        write_json(workdir / "summary.json", dict(sorted(results.items())))
        log(f"[{len(results)}/{len(runs)} {time.time() - t0:.0f} s] {name}: Fréchet {summary['frechet_mean']:.3f}")

    if jobs <= 1:
        for name, cfg in runs.items():
            record(name, run_one(cfg, workdir / name))
        return results
    pool = cf.ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"))
    previous = signal.signal(signal.SIGTERM, _interrupt)  # a kill of the sweep stops its workers too
    try:
        futures = {pool.submit(run_one, cfg, workdir / name): name for name, cfg in runs.items()}
        for f in cf.as_completed(futures):
            try:
                record(futures[f], f.result())
            except Exception as e:  # noqa: BLE001  (one failed run must not lose the others)
                log(f"{futures[f]}: failed: {type(e).__name__}: {e}")
    except BaseException:  # interrupted: no worker may go on writing the run directories (they resume on rerun)
        for proc in list((pool._processes or {}).values()):
            proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
    pool.shutdown()
    return results


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")
