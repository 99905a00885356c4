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

from esl_mjx.errors import InvalidConfigError
from esl_mjx.run import fault_injection as fi
from esl_mjx.run.cli import parser, run_cli
from esl_mjx.run.fault_injection import same_metrics
from esl_mjx.run.run_dir import CHECKPOINTS, METRICS, read_json

ROOT = pathlib.Path(__file__).resolve().parents[1]
KINDS = ("lasa", "sim", "multi")
CKPT_EVERY = {"lasa": 5, "sim": 2, "multi": 5}
STEPS = {"lasa": 30, "sim": 8, "multi": 20}

__all__ = ["KINDS", "CKPT_EVERY", "STEPS", "worker_cmd", "ckpt_dir", "ckpt_steps", "same_metrics", "kill_and_resume",
           "corrupt", "measure", "render", "main"]


def _run_worker(kind: str, workdir: str, progress: bool) -> dict:
    """One tiny run of ``kind`` in ``workdir``. The single-task and multi-task values are pinned here,
    not taken from ``train.configs`` (which is tuned), so the report's runs stay the same."""
    import esl_mjx  # noqa: F401  (XLA flags before JAX starts)

    if kind == "lasa":
        from esl_mjx.learn.config import (DataConfig, EvaluationConfig, OptimiserConfig, ReadoutConfig, ReservoirConfig,
                                          RunConfig)
        from esl_mjx.learn.pipeline import train_and_evaluate

        cfg = RunConfig(model="esl", shape="Sshape", seed=0, checkpoint_every=CKPT_EVERY[kind],
                        reservoir=ReservoirConfig(spectral_radius=0.5, leak=0.75, input_scale=2.0, n_nodes=64),
                        data=DataConfig(window_stride=48, n_windows=21, input_noise=0.02, noise_from_window=1),
                        optimiser=OptimiserConfig(lr_peak=1e-3, warmup_steps=10, steps=STEPS[kind],
                                                  decay_steps=STEPS[kind] - 10),
                        readout=ReadoutConfig(ridge=1e-8),
                        evaluation=EvaluationConfig(noise_scales=(0.0, 1.0), noise_repeats=1, latency_repeats=1))
        return train_and_evaluate(cfg, workdir, progress=progress)
    if kind == "sim":
        from esl_mjx.sim.pipeline import train_and_evaluate
        from esl_mjx.sim.point_writer import PointWriter
        from train.configs.sim import default_config

        cfg = default_config(n_nodes=64, steps=STEPS[kind], checkpoint_every=CKPT_EVERY[kind], points=49, batch=4,
                             eval_noise=(0.0, 0.5), eval_points=49, noise=0.1)
        return train_and_evaluate(cfg, workdir, writer=PointWriter(), progress=progress)
    from esl_mjx.learn.config import (DataConfig, EvaluationConfig, OptimiserConfig, ReadoutConfig, ReservoirConfig,
                                      RunConfig)
    from esl_mjx.multitask.config import MultiTaskConfig
    from esl_mjx.multitask.pipeline import train_and_evaluate

    run = RunConfig(model="esl", shape="CShape", hidden=8, checkpoint_every=CKPT_EVERY[kind],
                    optimiser=OptimiserConfig(steps=STEPS[kind], decay_steps=STEPS[kind] - 10),
                    evaluation=EvaluationConfig(noise_scales=(0.0,), latency_repeats=1),
                    reservoir=ReservoirConfig(n_nodes=64, connectivity=0.1))
    cfg = MultiTaskConfig(shapes=("C", "L"), run=run, demos_per_step=2, heldout=False, d_model=16, heads=2, depth=1,
                          widths=(4, 8), image_size=16)
    # progress lines go to stderr ("step i/n"), which the fault injector parses
    return train_and_evaluate(cfg, pathlib.Path(workdir), log=lambda m: print(m, file=sys.stderr, flush=True))


def worker_cmd(kind: str, workdir: str | os.PathLike) -> list[str]:
    """The command line of one tiny run (with progress on stderr)."""
    return [sys.executable, "-m", "bench.reliability", "worker", kind, "--workdir", str(workdir), "--progress"]


def ckpt_dir(kind: str, workdir: pathlib.Path) -> pathlib.Path:
    return workdir / CHECKPOINTS  # every pipeline's layout (docs/run_layout.md)


def _metrics_file(kind: str, workdir: pathlib.Path) -> pathlib.Path:
    return workdir / METRICS


def ckpt_steps(kind: str, workdir: pathlib.Path) -> list[int]:
    return fi.checkpoint_steps(ckpt_dir(kind, workdir))


def kill_and_resume(kind: str, workdir: pathlib.Path, plan: list[tuple[str, float]], timeout: float = 300.0) -> dict:
    """:func:`esl_mjx.run.fault_injection.kill_and_resume` of the ``kind`` worker in ``workdir``."""
    return fi.kill_and_resume(worker_cmd(kind, workdir), workdir, plan, ckpt_dir=ckpt_dir(kind, workdir),
                              metrics_file=_metrics_file(kind, workdir), cwd=ROOT, timeout=timeout)


def corrupt(kind: str, workdir: pathlib.Path, how: str) -> int:
    """Damages the newest checkpoint of a ``kind`` run (``"truncate"`` / ``"delete"``); returns its step."""
    return fi.corrupt_newest(ckpt_dir(kind, workdir), how)


def _kills(kind: str, base: pathlib.Path, rng: random.Random, kills: int) -> list[dict]:
    """``kills`` SIGKILLs of the ``kind`` worker, each resumed: one record per fault."""
    t0 = time.monotonic()
    subprocess.run(worker_cmd(kind, base / f"{kind}_ref"), cwd=ROOT, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    ref_s = time.monotonic() - t0  # the random kill moments span the whole run
    ref = read_json(_metrics_file(kind, base / f"{kind}_ref"))
    rows = []
    for i in range(kills):
        if i % 2 == 0:  # right after a checkpoint lands (orbax may still be finalising)
            plan = [("ckpt", CKPT_EVERY[kind] * rng.randint(1, STEPS[kind] // CKPT_EVERY[kind] - 1))]
        else:  # anywhere: start-up, compile, a step, a save, the evaluation
            plan = [("delay", round(rng.uniform(0.3, ref_s), 2))]
        out = kill_and_resume(kind, base / f"{kind}_{i}", plan)
        same, worst = same_metrics(ref, out["metrics"], 1e-5 if kind == "sim" else 0.0)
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


def _dash(v) -> str:
    return "-" if v is None else str(v)


def render(record: dict) -> str:
    """The Markdown report of a :func:`measure` record (``docs/reliability.md`` from
    ``docs/data/reliability.json``)."""
    lines = ["# Reliability: faults injected and what was lost", "",
             f"Produced by `{record['command']}` ({record['date']}, {record['machine']}; the record: "
             "`docs/data/reliability.json`, printed by `python -m bench.reliability --from docs/data/reliability.json`). "
             "Each run is a tiny training (64 reservoir nodes) through the real code path; see the module docstring of "
             "`bench/reliability.py`. The tests (`tests/test_fault_injection.py`) run a subset of the same faults.", "",
             "## SIGKILL during training, then rerun of the same command", "",
             "| run | fault | killed | step reached | resumed from | steps lost | ckpt every | final metrics |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in record["kills"]:
        worst, same = r["worst_difference"], r["same_metrics"]
        verdict = "bitwise equal" if worst == 0 and same else f"equal to {worst:.1e}" if same else f"DIFFERENT ({worst:.1e})"
        lines.append(f"| {r['run']} | {r['fault']} | {'yes' if r['killed'] else 'no (had finished)'} | "
                     f"{_dash(r['reached'])} | {r['resume_from']} | {_dash(r['lost'])} | {r['ckpt_every']} | {verdict} |")
    kills = record["kills"]
    within = sum((r["lost"] or 0) <= r["ckpt_every"] for r in kills)
    lines += ["", f"{len(kills)} kills: {within} lost at most one checkpoint interval, "
              f"{sum(r['same_metrics'] for r in kills)} ended with the uninterrupted run's metrics. \"Steps lost\" is "
              "the last step the progress output showed minus the checkpoint resumed from (the progress output lags, "
              "so it is a lower bound within one interval).", "", "## Damaged newest checkpoint", "",
              "| run | damage | outcome |", "|---|---|---|"]  # fmt: skip
    for d in record["damage"]:
        if d["rc"] == 0 and d["warning"]:
            outcome = (f"reported (`{d['warning'][:90]}…`), resumed from the previous checkpoint; "
                       f"lost {d['lost']} steps")
        elif d["rc"] == 0:
            outcome = "not detected (restored without error)"
        else:
            outcome = f"**not handled**: exit {d['rc']}, traceback (`{d['last_stderr_line'][:90]}`)"
        lines.append(f"| {d['run']} | {d['damage']} the largest file of checkpoint {d['step']} | {outcome} |")
    lines += ["", "Every run kind restores through `CheckpointStore.restore_newest_valid` "
              "(`esl_mjx.run.checkpoint_store`): a damaged checkpoint is reported in one line, moved to "
              "`corrupt_checkpoints/`, and the previous one is used.", "",
              "## SIGKILL of an output writer (`eval.dataset`)", "",
              "| killed after (s) | exit | files under final names | partial files |", "|---|---|---|---|"]
    for w in record["writers"]:
        lines.append(f"| {w['delay']} | {w['rc']} | {', '.join(w['files']) or '-'} | {', '.join(w['partial']) or 'none'} |")
    lines += ["", "Every output goes through `esl_mjx.run.atomic_write.atomic_path` (temporary name, fsync, rename), so a "
              "killed writer leaves either the complete file or none; it can leave a hidden `.NAME.tmp.*` file, "
              "which no reader opens.", ""]
    return "\n".join(lines)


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
        _run_worker(args.kind, args.workdir, args.progress)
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
