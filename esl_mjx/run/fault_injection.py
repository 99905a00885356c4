"""Fault injection for resumable runs: SIGKILL a run at a chosen moment, rerun it, compare with an
uninterrupted run; damage its newest checkpoint; kill an output writer and look for partial files.

A run is any command line that trains into a workdir (checkpoints under ``ckpt_dir``, progress on
stderr as a tqdm bar ``i/n [`` or ``step i/n`` lines) and ends by writing its metrics JSON.
``bench/reliability.py`` drives this with tiny runs of every pipeline; the tests run a subset.

>>> same_metrics({"frechet": 1.0, "train_seconds": 3.0}, {"frechet": 1.0, "train_seconds": 9.0})
(True, 0.0)
>>> last_progress("esl S:  40%|####| 12/30 [00:01<00:02]\\nstep 14/30")
14
"""

from __future__ import annotations

import json
import os
import pathlib
import re
import signal
import subprocess
import time
from collections.abc import Iterator
from typing import Any

from esl_mjx.run.run_dir import read_json

__all__ = ["TIMING_KEYS", "checkpoint_steps", "comparable", "same_metrics", "last_progress", "kill_and_resume",
           "corrupt_newest", "kill_writer"]

# Wall-clock values, which differ between any two runs: left out of every comparison.
TIMING_KEYS = frozenset({"train_seconds", "total_seconds", "latency_ms", "latency", "device", "arm_steps_per_s",
                         "step_seconds", "peak_memory_gb"})
_PROGRESS = re.compile(r"(\d+)/(\d+) \[|step (\d+)/(\d+)")


def checkpoint_steps(ckpt_dir: pathlib.Path) -> list[int]:
    """Finished checkpoint steps (orbax renames a finished temporary folder to the step number)."""
    return sorted(int(p.name) for p in ckpt_dir.iterdir() if p.name.isdigit()) if ckpt_dir.is_dir() else []


def comparable(m: dict) -> dict:
    """The metrics without wall-clock values (:data:`TIMING_KEYS`, at any depth)."""
    return {k: comparable(v) if isinstance(v, dict) else v for k, v in m.items() if k not in TIMING_KEYS}


def _flat(x: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _flat(v, f"{prefix}{k}.")
    elif isinstance(x, list) and x and not isinstance(x[0], str):
        for i, v in enumerate(x):
            yield from _flat(v, f"{prefix}{i}.")
    else:
        yield prefix.rstrip("."), x


def same_metrics(a: dict, b: dict, rtol: float = 0.0) -> tuple[bool, float]:
    """``(equal, largest relative difference)`` of two metric dicts (timings left out); floats may
    differ by ``rtol`` relative, everything else must be equal; NaN equals NaN."""
    fa, fb = dict(_flat(comparable(a))), dict(_flat(comparable(b)))
    if fa.keys() != fb.keys():
        return False, float("inf")
    worst = 0.0
    for k in fa:
        x, y = fa[k], fb[k]
        if isinstance(x, float) or isinstance(y, float):
            if x == y or (x != x and y != y):
                continue
            worst = max(worst, abs(x - y) / max(abs(x), abs(y), 1e-30))
        elif x != y:
            return False, float("inf")
    return worst <= rtol, worst


def last_progress(text: str) -> int | None:
    """The last training step a run reported on stderr (tqdm bar or ``step i/n`` line)."""
    last = None
    for m in _PROGRESS.finditer(text):
        last = int(m.group(1) or m.group(3))
    return last


def kill_and_resume(cmd: list[str], workdir: pathlib.Path, plan: list[tuple[str, float]], *, ckpt_dir: pathlib.Path,
                    metrics_file: pathlib.Path, cwd: str | os.PathLike, timeout: float = 300.0,
                    env: dict | None = None) -> dict:  # fmt: skip
    """Runs ``cmd``, SIGKILLs it as ``plan`` says, then reruns it to the end.

    ``plan``: ``("ckpt", k)`` kills as soon as checkpoint step ``k`` is on disk; ``("delay", s)``
    kills ``s`` seconds after start. Returns the final metrics, the leftover non-step entries of
    ``ckpt_dir``, the final run's stderr, and one record per kill: the step reached (from the
    progress output), the checkpoint resumed from, the steps lost.
    """
    env = {**os.environ, **(env or {})}
    records = []
    for what, value in plan:
        log = workdir.parent / f"{workdir.name}.kill{len(records)}.log"
        with open(log, "w") as err:
            p = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=err)
            t0 = time.monotonic()
            while p.poll() is None and time.monotonic() - t0 < timeout:
                if what == "ckpt" and int(value) in checkpoint_steps(ckpt_dir):
                    break
                if what == "delay" and time.monotonic() - t0 >= value:
                    break
                time.sleep(0.02)
            finished = p.poll() is not None
            if not finished:
                p.send_signal(signal.SIGKILL)
            p.wait()
        reached = last_progress(log.read_text(errors="replace"))
        steps = checkpoint_steps(ckpt_dir)
        resume = steps[-1] if steps else 0
        records.append(dict(fault=f"SIGKILL {'after checkpoint' if what == 'ckpt' else 'at'} "
                                  f"{value:g}{'' if what == 'ckpt' else ' s'}",
                            killed=not finished, rc=p.returncode, reached=reached, resume_from=resume,
                            lost=None if reached is None else max(reached - resume, 0),
                            seconds=round(time.monotonic() - t0, 2)))  # fmt: skip
    log = workdir.parent / f"{workdir.name}.final.log"
    with open(log, "w") as err:
        rc = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=err, timeout=timeout).returncode
    if rc != 0:
        raise RuntimeError(f"resumed run {' '.join(cmd)} exited {rc}: {log.read_text()[-2000:]}")
    final = read_json(metrics_file)
    leftovers = [p.name for p in ckpt_dir.iterdir() if not p.name.isdigit()]
    return dict(records=records, metrics=final, leftovers=leftovers, final_log=log.read_text(errors="replace"))


def corrupt_newest(ckpt_dir: pathlib.Path, how: str) -> int:
    """Damages the newest checkpoint under ``ckpt_dir``: ``"truncate"`` its largest data file to 100
    bytes, ``"delete"`` that file. Returns the damaged step."""
    if how not in ("truncate", "delete"):
        raise ValueError(f"how must be 'truncate' or 'delete', got {how!r}")
    step = checkpoint_steps(ckpt_dir)[-1]
    files = sorted((f for f in (ckpt_dir / str(step)).rglob("*") if f.is_file()), key=lambda f: f.stat().st_size)
    if how == "truncate":
        os.truncate(files[-1], 100)
    else:
        files[-1].unlink()
    return step


def _complete(path: pathlib.Path) -> bool:
    """Whether a JSON or PNG file reads whole."""
    try:
        if path.suffix == ".json":
            json.loads(path.read_text())
        else:
            from PIL import Image

            Image.open(path).load()
    except Exception:  # noqa: BLE001  (any failure to read is a partial file)
        return False
    return True


def kill_writer(cmd: list[str], out: pathlib.Path, delay: float, cwd: str | os.PathLike) -> dict:
    """Runs ``cmd`` (which writes JSON / PNG files into ``out``) and SIGKILLs it after ``delay`` s if it
    is still running; returns its exit status, the files under final names and those not complete."""
    p = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        p.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGKILL)
        p.wait()
    names = sorted(f.name for f in out.iterdir() if not f.name.startswith(".")) if out.is_dir() else []
    partial = [n for n in names if pathlib.Path(n).suffix in (".json", ".png") and not _complete(out / n)]
    return dict(delay=round(delay, 2), rc=p.returncode, files=names, partial=partial)
