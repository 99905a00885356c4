"""Fault injection: SIGKILL runs at random points, resume them, compare with an uninterrupted run.

    python -m bench.reliability [--kills 5] [--seed 0] [--json docs/data/reliability.json] [--out docs/reliability.md]
    python -m bench.reliability --from docs/data/reliability.json [--out docs/reliability.md]   # print only
    python -m bench.reliability worker {lasa,sim,multi} --workdir DIR [--progress]   # what gets killed

Each ``worker`` is one tiny training run (64 reservoir nodes, checkpoints every few steps) through
the real code path: the single-task, the sim (end to end, with the fast point writer
:mod:`esl_mjx.sim.point_writer` instead of MJX) and the multi-task pipeline. The report kills each
``--kills`` times (after a checkpoint appears, or at a random moment), reruns the same command, and
checks the final metrics against an uninterrupted run (bitwise for ``lasa`` and ``multi``, to float
tolerance for ``sim``); it damages the newest checkpoint (truncated data file, deleted metadata) and
checks the run falls back to the previous one; it kills output writers (``eval.dataset``) and checks
that no partial file is left under its final name (:mod:`esl_mjx.run.fault_injection`). What it
measured is a JSON record (:func:`measure`); the Markdown report is printed from it (:func:`render`),
both written atomically.
"""

from __future__ import annotations

import json
import os
import pathlib
import random
import shutil
import subprocess
import sys
import tempfile
import time

from bench.reliability_report import render
from bench.reliability_runs import (CKPT_EVERY, KINDS, ROOT, STEPS, corrupt, kill_and_resume, metrics_file,
                                    run_worker, worker_cmd)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run import fault_injection as fi
from esl_mjx.run.cli import parser, run_cli
from esl_mjx.run.run_dir import METRICS, read_json

__all__ = ["measure", "main"]


def _kills(kind: str, base: pathlib.Path, rng: random.Random, kills: int) -> list[dict]:
    """``kills`` SIGKILLs of the ``kind`` worker, each resumed: one record per fault."""
    t0 = time.monotonic()
    subprocess.run(worker_cmd(kind, base / f"{kind}_ref"), cwd=ROOT, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    ref_s = time.monotonic() - t0  # the random kill moments span the whole run
    ref = read_json(metrics_file(kind, base / f"{kind}_ref"))
    rows = []
    for i in range(kills):
        if i % 2 == 0:  # right after a checkpoint lands (orbax may still be finalising)
            plan = [("ckpt", CKPT_EVERY[kind] * rng.randint(1, STEPS[kind] // CKPT_EVERY[kind] - 1))]
        else:  # anywhere: start-up, compile, a step, a save, the evaluation
            plan = [("delay", round(rng.uniform(0.3, ref_s), 2))]
        out = kill_and_resume(kind, base / f"{kind}_{i}", plan)
        same, worst = fi.same_metrics(ref, out["metrics"], 1e-5 if kind == "sim" else 0.0)
        rows += [{"run": kind, "fault": r["fault"], "killed": bool(r["killed"]), "reached": r["reached"],
                  "resume_from": r["resume_from"], "lost": r["lost"], "ckpt_every": CKPT_EVERY[kind],
                  "same_metrics": bool(same), "worst_difference": float(worst)} for r in out["records"]]
    return rows


def _damage(kind: str, base: pathlib.Path, how: str) -> dict:
    """The ``kind`` reference run with its newest checkpoint damaged (``how``), rerun: what it did."""
    wd = base / f"{kind}_dmg_{how}"
    shutil.copytree(base / f"{kind}_ref", wd)
    for name in (METRICS, "sim_metrics.json", "rollouts.npz"):  # sim_metrics.json: the sim's old name, still written
        (wd / name).unlink(missing_ok=True)
    step = corrupt(kind, wd, how)
    p = subprocess.run(worker_cmd(kind, wd), cwd=ROOT, capture_output=True, text=True, timeout=300)
    warn = [ln for ln in p.stderr.splitlines() if "unreadable" in ln]
    last = [ln for ln in p.stderr.splitlines() if ln.strip()][-1:]
    return {"run": kind, "damage": how, "step": step, "rc": p.returncode, "warning": warn[0] if warn else None,
            "last_stderr_line": (last or [""])[0], "lost": CKPT_EVERY[kind]}


def measure(kills: int, seed: int, base: pathlib.Path) -> dict:
    """Every fault of the module docstring, run in folder ``base``: the record :func:`render` prints."""
    rng = random.Random(seed)
    kill_rows = [row for kind in KINDS for row in _kills(kind, base, rng, kills)]
    damage = [_damage(kind, base, how) for kind in KINDS for how in ("truncate", "delete")]
    writers = []
    for i in range(kills):  # eval.dataset takes ~2-7 s here: kill it mid-write
        out = base / f"dataset_{i}"
        r = fi.kill_writer([sys.executable, "-m", "eval.dataset", "--out", str(out)], out, rng.uniform(0.5, 4.0), ROOT)
        writers.append({k: r[k] for k in ("delay", "rc", "files", "partial")})
    return {"command": f"python -m bench.reliability --kills {kills} --seed {seed}", "date": time.strftime("%Y-%m-%d"),
            "machine": f"{os.cpu_count()}-core CPU", "kills": kill_rows, "damage": damage, "writers": writers}


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


def _main(argv: list[str] | None = None) -> None:
    p = parser("bench.reliability", __doc__)
    sub = p.add_subparsers(dest="cmd")
    w = sub.add_parser("worker")
    w.add_argument("kind", choices=KINDS)
    w.add_argument("--workdir", required=True)
    w.add_argument("--progress", action="store_true")
    p.add_argument("--kills", type=int, default=5, help="SIGKILLs per run kind")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=str(ROOT / "docs" / "data" / "reliability.json"), help="the record written")
    p.add_argument("--from", dest="record", help="print the report of this record instead of measuring")
    p.add_argument("--out", default=str(ROOT / "docs" / "reliability.md"))
    args = p.parse_args(argv)
    if args.cmd == "worker":
        run_worker(args.kind, args.workdir, args.progress)
        return
    from esl_mjx.run.atomic_write import write_text

    if args.record:
        record = read_json(args.record)  # a typed error naming the file: missing, cut, not an object
        if not {"command", "kills", "damage", "writers"} <= set(record):
            raise InvalidConfigError(f"--from {args.record!r} is not a bench.reliability record")
        write_text(args.out, render(record))
        print(f"wrote {args.out}")
        return
    if args.kills < 1:
        p.error(f"--kills must be >= 1, got {args.kills}")
    with tempfile.TemporaryDirectory(prefix="reliability_") as base:
        record = measure(args.kills, args.seed, pathlib.Path(base))
    write_text(args.json, json.dumps(record, indent=1) + "\n")
    write_text(args.out, render(record))
    print(f"wrote {args.json}, {args.out}")


if __name__ == "__main__":
    sys.exit(main())
