"""Fault injection: SIGKILL runs at random points, resume them, compare with an uninterrupted run.

    python -m bench.reliability [--kills 5] [--seed 0] [--out docs/reliability.md]
    python -m bench.reliability worker {lasa,sim,multi} --workdir DIR [--progress]   # what gets killed

Each ``worker`` is one tiny training run (64 reservoir nodes, checkpoints every few steps)
through the real code path: :func:`esl_mjx.learn.pipeline.train_and_evaluate` (``train.lasa``),
:func:`train.sim.train_and_evaluate` (end to end, with the fast point writer of the tests
instead of MJX) and :func:`train.lasa_multi.train_and_evaluate`. The report kills each
``--kills`` times (after a checkpoint appears, or at a random moment), reruns the same
command, and checks the final metrics against an uninterrupted run (bitwise for ``lasa``
and ``multi``, to float tolerance for ``sim``); it damages the newest checkpoint
(truncated data file, deleted metadata) and checks the run falls back to the previous one;
it kills output writers (``eval.dataset``) and checks that no partial file is left under
its final name. The Markdown report is written atomically.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
KINDS = ("lasa", "sim", "multi")
TIMING_KEYS = {"train_seconds", "total_seconds", "latency_ms", "latency", "device", "arm_steps_per_s", "step_seconds",
               "peak_memory_gb"}
CKPT_EVERY = {"lasa": 5, "sim": 2, "multi": 5}
STEPS = {"lasa": 30, "sim": 8, "multi": 20}

__all__ = ["KINDS", "worker_cmd", "ckpt_steps", "comparable", "same_metrics", "kill_and_resume", "corrupt",
           "main"]


# ---------------------------------------------------------------- the runs that get killed
def _run_worker(kind: str, workdir: str, progress: bool) -> dict:
    import dataclasses

    import esl_mjx  # noqa: F401  (XLA flags before JAX starts)

    if kind == "lasa":
        from esl_mjx.learn.pipeline import train_and_evaluate
        from esl_mjx.learn.config import RunConfig

        # every value pinned here (not train.configs, which its owner tunes): reruns must match
        cfg = RunConfig(model="esl", shape="Sshape", seed=0, spectral_radius=0.5, leak=0.75, input_scale=2.0,
                        window_stride=48, n_windows=21, input_noise=0.02, noise_from_window=1, lr_peak=1e-3,
                        ridge=1e-8, warmup_steps=10)
        cfg = dataclasses.replace(cfg, n_nodes=64, steps=STEPS[kind],
                                  checkpoint_every=CKPT_EVERY[kind], decay_steps=STEPS[kind] - 10,
                                  noise_scales=(0.0, 1.0), noise_repeats=1, latency_repeats=1)
        return train_and_evaluate(cfg, workdir, progress=progress)
    if kind == "sim":
        sys.path.insert(0, str(ROOT / "tests"))
        from point_writer import PointWriter
        from train import sim
        from train.sim_configs import default_config

        cfg = default_config(steps=STEPS[kind], checkpoint_every=CKPT_EVERY[kind], n_nodes=64, points=49, batch=4,
                             eval_noise=(0.0, 0.5), eval_points=49, noise=0.1)
        return sim.train_and_evaluate(cfg, workdir, writer=PointWriter(), progress=progress)
    if kind == "multi":
        from esl_mjx.multitask.config import MultiTaskConfig
        from train import lasa_multi

        cfg = MultiTaskConfig(model="esl", shapes=("C", "L"), steps=STEPS[kind], checkpoint_every=CKPT_EVERY[kind],
                              demos_per_step=2, heldout=False, d_model=16, heads=2, depth=1, widths=(4, 8),
                              image_size=16, hidden=8, noise_scales=(0.0,), latency_repeats=1,
                              overrides=(("n_nodes", 64), ("connectivity", 0.1)))
        # progress lines go to stderr ("step i/n"), which the fault injector parses
        return lasa_multi.train_and_evaluate(cfg, pathlib.Path(workdir),
                                             log=lambda m: print(m, file=sys.stderr, flush=True))
    raise SystemExit(f"error: unknown worker kind {kind!r}; valid: {', '.join(KINDS)}")


def worker_cmd(kind: str, workdir: str | os.PathLike) -> list[str]:
    """The command line of one tiny run (with progress on stderr)."""
    return [sys.executable, "-m", "bench.reliability", "worker", kind, "--workdir", str(workdir), "--progress"]


def ckpt_dir(kind: str, workdir: pathlib.Path) -> pathlib.Path:
    return workdir / ("ckpt" if kind == "multi" else "checkpoints")


def ckpt_steps(kind: str, workdir: pathlib.Path) -> list[int]:
    """Finished checkpoint steps (orbax renames a finished temporary folder to the step number)."""
    d = ckpt_dir(kind, workdir)
    return sorted(int(p.name) for p in d.iterdir() if p.name.isdigit()) if d.is_dir() else []


def metrics_file(kind: str, workdir: pathlib.Path) -> pathlib.Path:
    return workdir / ("sim_metrics.json" if kind == "sim" else "metrics.json")


def comparable(m: dict) -> dict:
    """The metrics without wall-clock values."""
    out = {}
    for k, v in m.items():
        if k in TIMING_KEYS:
            continue
        out[k] = comparable(v) if isinstance(v, dict) else v
    return out


def _flat(x, prefix=""):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _flat(v, f"{prefix}{k}.")
    elif isinstance(x, list) and x and not isinstance(x[0], str):
        for i, v in enumerate(x):
            yield from _flat(v, f"{prefix}{i}.")
    else:
        yield prefix.rstrip("."), x


def same_metrics(a: dict, b: dict, rtol: float = 0.0) -> tuple[bool, float]:
    """``(equal, largest relative difference)`` of two metric dicts (timings left out)."""
    fa, fb = dict(_flat(comparable(a))), dict(_flat(comparable(b)))
    if fa.keys() != fb.keys():
        return False, float("inf")
    worst = 0.0
    for k in fa:
        x, y = fa[k], fb[k]
        if isinstance(x, float) or isinstance(y, float):
            if x == y or (x != x and y != y):
                continue
            d = abs(x - y) / max(abs(x), abs(y), 1e-30)
            worst = max(worst, d)
        elif x != y:
            return False, float("inf")
    return worst <= rtol, worst


_PROGRESS = re.compile(r"(\d+)/(\d+) \[|step (\d+)/(\d+)")


def _progress(text: str) -> int | None:
    """The last training step a worker reported on stderr (tqdm bar or ``step i/n`` line)."""
    last = None
    for m in _PROGRESS.finditer(text):
        last = int(m.group(1) or m.group(3))
    return last


def kill_and_resume(kind: str, workdir: pathlib.Path, plan: list[tuple[str, float]], timeout: float = 300.0,
                    env: dict | None = None) -> dict:
    """Runs the worker, SIGKILLs it as ``plan`` says, then reruns it to the end.

    ``plan``: ``("ckpt", k)`` kills as soon as checkpoint step ``k`` is on disk; ``("delay", s)``
    kills ``s`` seconds after start. Returns the final metrics and one record per kill:
    the step reached (from the progress output), the checkpoint resumed from, steps lost.
    """
    env = {**os.environ, **(env or {})}
    records = []
    for what, value in plan:
        log = workdir.parent / f"{workdir.name}.kill{len(records)}.log"
        with open(log, "w") as err:
            p = subprocess.Popen(worker_cmd(kind, workdir), cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=err)
            t0 = time.monotonic()
            while p.poll() is None and time.monotonic() - t0 < timeout:
                if what == "ckpt" and (int(value) in ckpt_steps(kind, workdir)):
                    break
                if what == "delay" and time.monotonic() - t0 >= value:
                    break
                time.sleep(0.02)
            finished = p.poll() is not None
            if not finished:
                p.send_signal(signal.SIGKILL)
            p.wait()
        reached = _progress(log.read_text(errors="replace"))
        steps = ckpt_steps(kind, workdir)
        resume = steps[-1] if steps else 0
        records.append(dict(fault=f"SIGKILL {'after checkpoint' if what == 'ckpt' else 'at'} "
                                  f"{value:g}{'' if what == 'ckpt' else ' s'}",
                            killed=not finished, rc=p.returncode, reached=reached, resume_from=resume,
                            lost=None if reached is None else max(reached - resume, 0), seconds=round(time.monotonic() - t0, 2)))
    log = workdir.parent / f"{workdir.name}.final.log"
    with open(log, "w") as err:
        rc = subprocess.run(worker_cmd(kind, workdir), cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=err,
                            timeout=timeout).returncode
    if rc != 0:
        raise RuntimeError(f"resumed {kind} run exited {rc}: {log.read_text()[-2000:]}")
    final = json.loads(metrics_file(kind, workdir).read_text())
    leftovers = [p.name for p in ckpt_dir(kind, workdir).iterdir() if not p.name.isdigit()]
    return dict(records=records, metrics=final, leftovers=leftovers, final_log=log.read_text(errors="replace"))


def corrupt(kind: str, workdir: pathlib.Path, how: str) -> int:
    """Damages the newest checkpoint of ``workdir``: ``"truncate"`` its largest data file to 100
    bytes, ``"delete"`` that file. Returns the damaged step."""
    step = ckpt_steps(kind, workdir)[-1]
    files = sorted((f for f in (ckpt_dir(kind, workdir) / str(step)).rglob("*") if f.is_file()),
                   key=lambda f: f.stat().st_size)
    target = files[-1]
    if how == "truncate":
        os.truncate(target, 100)
    elif how == "delete":
        target.unlink()
    else:
        raise ValueError(how)
    return step


# ---------------------------------------------------------------- the report
def _reference(kind: str, base: pathlib.Path) -> tuple[dict, float]:
    wd = base / f"{kind}_ref"
    t0 = time.monotonic()
    subprocess.run(worker_cmd(kind, wd), cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return json.loads(metrics_file(kind, wd).read_text()), time.monotonic() - t0


def _writer_kills(base: pathlib.Path, rng: random.Random, kills: int) -> list[dict]:
    """Kills ``eval.dataset`` at random moments; any file under a final name must be complete."""
    from PIL import Image

    rows = []
    for i in range(kills):
        out = base / f"dataset_{i}"
        p = subprocess.Popen([sys.executable, "-m", "eval.dataset", "--out", str(out)], cwd=ROOT,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        delay = rng.uniform(0.5, 4.0)  # eval.dataset takes ~2-7 s here: kill it mid-write
        try:
            p.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGKILL)
            p.wait()
        partial = []
        names = sorted(f.name for f in out.iterdir()) if out.is_dir() else []
        if "lasa_summary.json" in names:
            try:
                json.loads((out / "lasa_summary.json").read_text())
            except ValueError:
                partial.append("lasa_summary.json")
        if "lasa_shapes.png" in names:
            try:
                Image.open(out / "lasa_shapes.png").load()
            except Exception:  # noqa: BLE001
                partial.append("lasa_shapes.png")
        rows.append(dict(delay=round(delay, 2), rc=p.returncode, files=names, partial=partial))
    return rows


def report(kills: int, seed: int, base: pathlib.Path) -> str:
    rng = random.Random(seed)
    lines = ["# Reliability: faults injected and what was lost", "",
             f"Produced by `python -m bench.reliability --kills {kills} --seed {seed}` "
             f"({time.strftime('%Y-%m-%d')}, {os.cpu_count()}-core CPU). Each run is a tiny training "
             "(64 reservoir nodes) through the real code path; see the module docstring of "
             "`bench/reliability.py`. The tests (`tests/test_fault_injection.py`) run a subset of the same faults.", ""]
    lines += ["## SIGKILL during training, then rerun of the same command", "",
              "| run | fault | killed | step reached | resumed from | steps lost | ckpt every | final metrics |",
              "|---|---|---|---|---|---|---|---|"]
    summary = []
    for kind in KINDS:
        ref, ref_s = _reference(kind, base)
        rtol = 1e-5 if kind == "sim" else 0.0
        for i in range(kills):
            wd = base / f"{kind}_{i}"
            if i % 2 == 0:  # right after a checkpoint lands (orbax may still be finalising)
                plan = [("ckpt", CKPT_EVERY[kind] * rng.randint(1, STEPS[kind] // CKPT_EVERY[kind] - 1))]
            else:  # anywhere: start-up, compile, a step, a save, the evaluation
                plan = [("delay", round(rng.uniform(0.3, ref_s), 2))]
            out = kill_and_resume(kind, wd, plan)
            same, worst = same_metrics(ref, out["metrics"], rtol)
            verdict = ("bitwise equal" if worst == 0 and same else f"equal to {worst:.1e}" if same
                       else f"DIFFERENT ({worst:.1e})")
            for r in out["records"]:
                lines.append(f"| {kind} | {r['fault']} | {'yes' if r['killed'] else 'no (had finished)'} | "
                             f"{r['reached'] if r['reached'] is not None else '-'} | {r['resume_from']} | {'-' if r['lost'] is None else r['lost']} | "
                             f"{CKPT_EVERY[kind]} | {verdict} |")
                summary.append((kind, (r["lost"] or 0) <= CKPT_EVERY[kind], same))
    ok_lost = sum(a for _, a, _ in summary)
    ok_same = sum(b for _, _, b in summary)
    lines += ["", f"{len(summary)} kills: {ok_lost} lost at most one checkpoint interval, {ok_same} ended with "
              "the uninterrupted run's metrics. \"Steps lost\" is the last step the progress output showed minus "
              "the checkpoint resumed from (the progress output lags, so it is a lower bound within one interval).", ""]

    lines += ["## Damaged newest checkpoint", "",
              "| run | damage | outcome |", "|---|---|---|"]
    for kind in KINDS:
        for how in ("truncate", "delete"):
            wd = base / f"{kind}_dmg_{how}"
            shutil.copytree(base / f"{kind}_ref", wd)
            for name in ("metrics.json", "sim_metrics.json", "rollouts.npz"):
                (wd / name).unlink(missing_ok=True)
            step = corrupt(kind, wd, how)
            p = subprocess.run(worker_cmd(kind, wd), cwd=ROOT, capture_output=True, text=True, timeout=300)
            warn = [ln for ln in p.stderr.splitlines() if "unreadable" in ln]
            if p.returncode == 0 and warn:
                outcome = f"reported (`{warn[0][:90]}…`), resumed from the previous checkpoint; lost {CKPT_EVERY[kind]} steps"
            elif p.returncode == 0:
                outcome = "not detected (restored without error)"
            else:
                last = [ln for ln in p.stderr.splitlines() if ln.strip()][-1:]
                outcome = f"**not handled**: exit {p.returncode}, traceback (`{(last or [''])[0][:90]}`)"
            lines.append(f"| {kind} | {how} the largest file of checkpoint {step} | {outcome} |")
    lines += ["", "Every run kind restores through `esl_mjx.run.checkpoint_recovery.restore_newest_valid` (for `lasa` and "
              "`sim` via `CheckpointStore.restore_newest_valid`): a damaged checkpoint is reported in one line, moved "
              "to `corrupt_checkpoints/`, and the previous one is used.", ""]

    rows = _writer_kills(base, rng, kills)
    lines += ["## SIGKILL of an output writer (`eval.dataset`)", "",
              "| killed after (s) | exit | files under final names | partial files |", "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['delay']} | {r['rc']} | {', '.join(r['files']) or '-'} | {', '.join(r['partial']) or 'none'} |")
    lines += ["", "Every output goes through `esl_mjx.run.atomic_write.atomic_path` (temporary name, fsync, rename), so a "
              "killed writer leaves either the complete file or none; it can leave a hidden `.NAME.tmp.*` file, "
              "which no reader opens.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.reliability", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd")
    w = sub.add_parser("worker")
    w.add_argument("kind", choices=KINDS)
    w.add_argument("--workdir", required=True)
    w.add_argument("--progress", action="store_true")
    p.add_argument("--kills", type=int, default=5, help="SIGKILLs per run kind")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=str(ROOT / "docs" / "reliability.md"))
    args = p.parse_args(argv)
    if args.cmd == "worker":
        _run_worker(args.kind, args.workdir, args.progress)
        return 0
    if args.kills < 1:
        p.error(f"--kills must be >= 1, got {args.kills}")
    from esl_mjx.run.atomic_write import write_text

    with tempfile.TemporaryDirectory(prefix="reliability_") as base:
        text = report(args.kills, args.seed, pathlib.Path(base))
    write_text(args.out, text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
