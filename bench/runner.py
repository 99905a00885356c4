"""One benchmark run as ``bench.run`` runs each: in a fresh process (so that one benchmark's compile cache,
memory or crash cannot touch another), under a time limit over its whole process group, with the load
average beside it; its output kept in a file and its record (status, seconds, Markdown tables) returned."""

from __future__ import annotations

import importlib.util
import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import NamedTuple

from bench.records import markdown_tables

__all__ = ["Benchmark", "has_gpu", "missing", "run_group", "load_average", "run_benchmark"]


class Benchmark(NamedTuple):
    name: str  # module bench.<name>
    quick: tuple[str, ...]  # arguments for --quick
    full: tuple[str, ...]  # arguments otherwise
    needs: tuple[str, ...] = ()  # importable modules, or "gpu"


def has_gpu() -> bool:
    try:
        out = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=20)
        return out.returncode == 0 and "GPU" in out.stdout
    except (OSError, subprocess.TimeoutExpired):
        return False


def missing(b: Benchmark, gpu: bool) -> str | None:
    """Why ``b`` cannot run here (its module, a GPU or a module it needs is missing); None if it can."""
    if not (pathlib.Path(__file__).parent / f"{b.name}.py").is_file():
        return f"bench/{b.name}.py not present"
    for need in b.needs:
        if need == "gpu" and not gpu:
            return "needs a GPU"
        if need != "gpu" and importlib.util.find_spec(need) is None:
            return f"needs {need} (not installed here)"
    return None


def run_group(cmd: list[str], timeout: float) -> tuple[int | None, str]:
    """``(exit code, stdout + stderr)`` of ``cmd``; code ``None`` past ``timeout`` seconds.

    The command runs in its own process group and the whole group is killed at the limit: a
    benchmark's own children (a worker pool) would otherwise run on beside the next benchmarks.
    """
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy(),
                         start_new_session=True)
    try:
        out, err = p.communicate(timeout=timeout)
        return p.returncode, out + err
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
        return None, (out or "") + (err or "")


def load_average() -> float | None:
    """The 1-minute load average (a shared machine's times are upper bounds); None where there is none."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def run_benchmark(b: Benchmark, argv: list[str], timeout: float, tail: int, out: pathlib.Path) -> dict:
    """Runs ``python -m bench.<name> argv`` (:func:`run_group`), writes its output to ``out/<name>.txt`` and
    returns its record: ``name``, ``status``, ``seconds``, ``load`` and ``load_after`` (the 1-minute load
    average before and after it), ``command``, ``tables`` (its Markdown tables as data) and ``tail`` (its
    last ``tail`` non-empty lines: a plain-text table)."""
    cmd = [sys.executable, "-m", f"bench.{b.name}", *argv]
    load = load_average()
    t0 = time.perf_counter()
    code, text = run_group(cmd, timeout)
    status = "timeout" if code is None else "ok" if code == 0 else f"exit {code}"
    seconds = time.perf_counter() - t0
    (out / f"{b.name}.txt").write_text(text)
    kept = [ln for ln in text.splitlines() if ln.strip()]
    return {"name": b.name, "status": status, "seconds": round(seconds), "load": load, "load_after": load_average(),
            "command": " ".join(cmd[2:]),
            "tables": markdown_tables(text), "tail": "\n".join(kept[-tail:])}
