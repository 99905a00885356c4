"""Transparent huge pages for XLA:CPU's buffers, on and off, each in a fresh process.

    python -m bench.hugepages step --rounds 3 --json F        # bench.native_batched, alternately
    python -m bench.hugepages default --workdir DIR --json F  # the default multi-task run, off then on
    python -m bench.hugepages --show F

XLA:CPU allocates every call's buffers afresh through glibc's ``malloc``; above its mmap threshold
each is a new mapping, so in 4 KB pages every call faults each page in again. glibc >= 2.35 asks the
kernel for transparent huge pages on those mappings when ``GLIBC_TUNABLES=glibc.malloc.hugetlb=1``
(``scripts/env.sh`` sets it); where THP is ``never``, or glibc is older, the setting does nothing.
The tunable is read at process start, so each side is its own child process: "on" with the
tunable, "off" with ``glibc.malloc.hugetlb`` removed from ``GLIBC_TUNABLES``. Each child's minor page
faults and peak resident memory come from ``wait4``.

* ``step``: ``--rounds`` rounds of ``python -m bench.native_batched --batches 1 70 --steps 7`` (the
  multi-task and single-task training steps, the native kernel), off and on in each round, the order
  alternating (off first in even rounds).
* ``default``: ``python -m train.lasa_multi --model esl --shapes paper --seed 0 --protocol train``
  once off (``DIR/off``) and once on (``DIR/on``) (``--sides on``: on alone), its log's stage times
  (:func:`stages`) and its choices (``metrics.json``), with the machine's float64 product rate right
  before and after each run (:func:`dgemm_gflops`).

Both write ``--json F`` after each child (a cut run keeps the finished ones) with the machine and the
1-minute load average before and after each child. ``--show F`` prints the tables of a kept record.
"""

from __future__ import annotations

import json
import os
import pathlib
import platform
import re
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence

from bench.records import print_kept
from bench.runner import load_average
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.cli import parser, run_cli

__all__ = ["child_env", "run_child", "stages", "dgemm_gflops", "show", "main"]

TUNABLE = "glibc.malloc.hugetlb"
STEP_COMMAND = ("-m", "bench.native_batched", "--batches", "1", "70", "--steps", "7")
DEFAULT_COMMAND = ("-m", "train.lasa_multi", "--model", "esl", "--shapes", "paper", "--seed", "0",
                   "--protocol", "train")


def child_env(hugepages: bool, env: dict[str, str] | None = None) -> dict[str, str]:
    """``env`` (default ``os.environ``) with ``glibc.malloc.hugetlb=1`` in ``GLIBC_TUNABLES`` (on) or
    removed from it (off); the other tunables stay.

    >>> child_env(False, {"GLIBC_TUNABLES": "glibc.malloc.hugetlb=1:glibc.malloc.arena_max=2"})["GLIBC_TUNABLES"]
    'glibc.malloc.arena_max=2'
    >>> child_env(True, {})["GLIBC_TUNABLES"]
    'glibc.malloc.hugetlb=1'
    """
    out = dict(os.environ if env is None else env)
    kept = [t for t in out.get("GLIBC_TUNABLES", "").split(":") if t and not t.startswith(TUNABLE + "=")]
    if hugepages:
        kept.append(TUNABLE + "=1")
    if kept:
        out["GLIBC_TUNABLES"] = ":".join(kept)
    else:
        out.pop("GLIBC_TUNABLES", None)
    return out


def run_child(args: Sequence[str], hugepages: bool) -> dict:
    """Runs ``python args`` with huge pages on or off (:func:`child_env`) and returns ``hugepages``,
    ``returncode``, ``wall_s``, ``minor_faults`` and ``max_rss_mb`` (from ``wait4``), ``load_before``,
    ``load_after`` and ``log``: its output lines, each ``[seconds since start, line]``."""
    load = load_average()
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         env=child_env(hugepages))
    log = [[round(time.perf_counter() - t0, 1), line.rstrip("\n")] for line in p.stdout]
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    return {"hugepages": hugepages, "returncode": p.returncode, "wall_s": round(time.perf_counter() - t0, 1),
            "minor_faults": usage.ru_minflt, "max_rss_mb": usage.ru_maxrss // 1024,
            "load_before": load, "load_after": load_average(), "log": log}


def stages(log: list[list], wall_s: float) -> dict[str, float]:
    """The default multi-task run's stage times (s) from its timestamped log: ``reservoir_and_ridge_selection``
    up to the line of the chosen reservoir and λ, ``recipe_selection`` from there to the last "recipe
    selection" line, ``warm_start`` to the "warm start" line, ``evaluation`` from there to the process's
    end, and ``inner_folds_sum``: the "(N s)" of every "inner fold" line added up.

    >>> log = [[30.0, "ridge selection: inner fold 1/7 (12 s): 1 2.5"], [40.0, "reservoir selection: "
    ...        "spectral_radius 0.9, λ 1 (inner score 2.5)"], [200.0, "recipe selection: validation demo 6, peak "
    ...        "0.001, 600 steps (160 s): validation Fréchet 2.4"], [209.5, "warm start: ridge fit (λ 1) in 9 s"]]
    >>> stages(log, 260.0)
    {'reservoir_and_ridge_selection': 40.0, 'recipe_selection': 160.0, 'warm_start': 9.5, 'evaluation': 50.5, 'inner_folds_sum': 12.0}
    """
    def last(pattern: str) -> float:
        hits = [t for t, line in log if re.search(pattern, line)]
        if not hits:
            raise ValueError(f"no log line matches {pattern!r}")
        return hits[-1]

    chosen = last(r"^reservoir selection: .*inner score")
    recipe = last(r"^recipe selection: ")
    warm = last(r"^warm start: ")
    folds = [float(m.group(1)) for _, line in log if (m := re.search(r"inner fold \d+/\d+ \((\d+) s\)", line))]
    return {"reservoir_and_ridge_selection": round(chosen, 1), "recipe_selection": round(recipe - chosen, 1),
            "warm_start": round(warm - recipe, 1), "evaluation": round(wall_s - warm, 1),
            "inner_folds_sum": float(sum(folds))}


def dgemm_gflops(n: int = 3000, repeats: int = 3) -> float:
    """This machine's float64 ``n``³ product rate now (GFLOP/s, the median of ``repeats``): a probe of its
    speed beside each child, since a shared machine's speed drifts between calls."""
    import numpy as np

    from bench.ridge import median_time

    a = np.random.default_rng(0).random((n, n))
    return round(2 * n**3 / median_time(lambda: a @ a, repeats)[0] / 1e9, 1)


def _commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def _header(what: str) -> dict:
    return {"what": what, "commit": _commit(), "date": time.strftime("%Y-%m-%d"), "machine": _cpu_model(),
            "cpu_count": os.cpu_count(), "glibc": "-".join(platform.libc_ver()), "thp": _thp(),
            "nothing_else_running": True}


def _cpu_model() -> str:
    try:
        lines = pathlib.Path("/proc/cpuinfo").read_text().splitlines()
        return next(ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name"))
    except (OSError, StopIteration):
        return platform.machine()


def _thp() -> str | None:
    try:
        return pathlib.Path("/sys/kernel/mm/transparent_hugepage/enabled").read_text().strip()
    except OSError:
        return None


def _step(rounds: int, path: str) -> dict:
    rec = {**_header("step"), "command": "python " + " ".join(STEP_COMMAND), "rounds": []}
    for i in range(rounds):
        rd = {}
        for on in ((False, True) if i % 2 == 0 else (True, False)):
            r = run_child(STEP_COMMAND, on)
            if r["returncode"] != 0:
                raise RuntimeError(f"round {i}, huge pages {on}: exit {r['returncode']}\n"
                                   + "\n".join(line for _, line in r["log"][-20:]))
            out = json.loads(next(line for _, line in reversed(r["log"]) if line.startswith("{")))
            rd["on" if on else "off"] = {**{k: v for k, v in r.items() if k != "log"}, **out}
            rd.setdefault("order", []).append("on" if on else "off")
            print(f"round {i} huge pages {'on' if on else 'off'}: multi-task step {out['multitask_step_s']:.3f} s, "
                  f"minor faults {r['minor_faults']:,}", flush=True)
        rec["rounds"].append(rd)
        write_json(path, rec)
    return rec


def _default(workdir: pathlib.Path, path: str, sides: Sequence[bool] = (False, True)) -> dict:
    rec = {**_header("default"), "command": "python " + " ".join(DEFAULT_COMMAND) + " --workdir DIR", "runs": []}
    for on in sides:
        wd = workdir / ("on" if on else "off")
        probe = dgemm_gflops()
        r = run_child([*DEFAULT_COMMAND, "--workdir", str(wd)], on)
        r["dgemm_gflops_before_after"] = [probe, dgemm_gflops()]
        if r["returncode"] != 0:
            raise RuntimeError(f"huge pages {on}: exit {r['returncode']}\n"
                               + "\n".join(line for _, line in r["log"][-20:]))
        m = json.loads((wd / "metrics.json").read_text())
        r.update(stages_s=stages(r["log"], r["wall_s"]), train_seconds=m["train_seconds"],
                 total_seconds=m["total_seconds"], frechet_mean=m["frechet_mean"],
                 chosen={"reservoir": m["reservoir"], "ridge": m["ridge"], "lr_peak": m["lr_peak"],
                         "bptt_steps": m["bptt_steps"]})
        rec["runs"].append(r)
        print(f"huge pages {'on' if on else 'off'}: {r['wall_s']:.0f} s, {r['stages_s']}", flush=True)
        write_json(path, rec)
    return rec


def show(path: str) -> str:
    """The tables of a kept ``step`` or ``default`` record; each ratio is on ÷ off of the same round or run pair."""
    rec = json.loads(pathlib.Path(path).read_text())
    out = [f"{rec['machine']}, {rec['cpu_count']} cores, {rec['glibc']}, THP {rec['thp']}, at {rec['commit']}"]
    if rec["what"] == "step":
        out += ["| round | order | multi-task step off (s) | on (s) | on ÷ off | LASA step off (ms) | on (ms) | "
                "minor faults off | on | load before (off, on) |", "|---|---|---|---|---|---|---|---|---|---|"]
        for i, rd in enumerate(rec["rounds"]):
            f, n = rd["off"], rd["on"]
            out.append(f"| {i} | {', '.join(rd['order'])} | {f['multitask_step_s']:.3f} | {n['multitask_step_s']:.3f} | "
                       f"{n['multitask_step_s'] / f['multitask_step_s']:.2f} | {f['lasa_step_s'] * 1e3:.2f} | "
                       f"{n['lasa_step_s'] * 1e3:.2f} | {f['minor_faults']:,} | {n['minor_faults']:,} | "
                       f"{f['load_before']:.2f}, {n['load_before']:.2f} |")
        ratios = [rd["on"]["multitask_step_s"] / rd["off"]["multitask_step_s"] for rd in rec["rounds"]]
        out.append(f"\nmedian on ÷ off, multi-task step: {statistics.median(ratios):.2f}")
    else:
        out += ["| huge pages | wall | reservoir + λ selection | inner folds (sum) | recipe selection | warm start | "
                "evaluation | peak memory | minor faults | load before → after |", "|---|---|---|---|---|---|---|---|---|---|"]
        for r in rec["runs"]:
            s = r["stages_s"]
            out.append(f"| {'on' if r['hugepages'] else 'off'} | {r['wall_s']:.0f} s | "
                       f"{s['reservoir_and_ridge_selection']:.0f} s | {s['inner_folds_sum']:.0f} s | "
                       f"{s['recipe_selection']:.0f} s | {s['warm_start']:.0f} s | {s['evaluation']:.0f} s | "
                       f"{r['max_rss_mb']} MB | {r['minor_faults']:,} | {r['load_before']:.2f} → {r['load_after']:.2f} |")
        for r in rec["runs"]:
            c = r["chosen"]
            out.append(f"\n{'on' if r['hugepages'] else 'off'} chose: reservoir {c['reservoir']}, λ {c['ridge']:g}, "
                       f"peak {c['lr_peak']:g}, {c['bptt_steps']} steps; Fréchet {r['frechet_mean']:.5f}")
        probes = [(r["hugepages"], r["dgemm_gflops_before_after"]) for r in rec["runs"] if "dgemm_gflops_before_after" in r]
        if probes:
            out.append("\nfloat64 3000³ product before, after each run: " + "; ".join(
                f"{'on' if h else 'off'} {b:.0f}, {a:.0f} GFLOP/s" for h, (b, a) in probes))
        if [r["hugepages"] for r in rec["runs"]] == [False, True]:
            off, on = rec["runs"]
            out.append(f"\non ÷ off: wall {on['wall_s'] / off['wall_s']:.2f}, recipe selection "
                       f"{on['stages_s']['recipe_selection'] / off['stages_s']['recipe_selection']:.2f}")
    return "\n".join(out)


def _main(argv: list[str] | None = None) -> None:
    p = parser("bench.hugepages", __doc__)
    p.add_argument("what", nargs="?", choices=("step", "default"))
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--workdir", default=None, help="default: the two runs' folders go in DIR/off and DIR/on")
    p.add_argument("--sides", default="off,on", help="default: which runs, in order (off,on; on; off)")
    p.add_argument("--json", default=None, metavar="F", help="the record, rewritten after each child")
    p.add_argument("--show", default=None, metavar="F", help="print the tables of a kept record")
    a = p.parse_args(argv)
    from esl_mjx.errors import InvalidConfigError

    if print_kept(a.show, show):
        return
    if a.what is None or a.json is None:
        raise InvalidConfigError("give step or default, and --json F (or --show F)")
    if a.rounds < 1:
        raise InvalidConfigError(f"--rounds {a.rounds} must be >= 1")
    sides = [{"off": False, "on": True}.get(x) for x in a.sides.split(",")]
    if None in sides or len(set(sides)) < len(sides):
        raise InvalidConfigError(f"--sides {a.sides!r}: off and/or on, each once")
    if a.what == "default":
        if a.workdir is None:
            raise InvalidConfigError("default needs --workdir DIR")
        workdir = pathlib.Path(a.workdir)
        if workdir.exists() and any(workdir.iterdir()):
            raise InvalidConfigError(f"--workdir {a.workdir!r} is not empty (a resumed run would not be timed whole)")
        _default(workdir, a.json, sides)
    else:
        _step(a.rounds, a.json)
    print(show(a.json))


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
