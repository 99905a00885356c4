"""The arm program's fine-tunes compiled ahead against compiled where they start, side by side.

    python -m bench.compile_ahead [--json F] [--rounds 1] [--quick]
    python -m bench.compile_ahead --show F

Runs ``python -m studies.arm program`` at toy sizes (two seeds, 100 nodes, 3 fine-tune steps of 2 arms on
49-point segments, FF end to end, both fine-tunes through the fast writer) with and without
``--no-compile-ahead``, alternating, each in a fresh process without a persistent compilation cache, and
prints from each run's ``timing.jsonl`` the seconds after its start at which: the ESL's fine-tune began
(its fits and controls done), its first step was done, FF's fine-tune was trained and evaluated, and the
report was written; the last row is each column's ratio ahead ÷ where it starts (medians over rounds).
On this CPU the thread's compile shares the two cores with the fits beside it, so the saving is smaller
than on a GPU machine's sixteen; a toy's times say where the wait goes, not what a study takes.
``--quick``: XLA's CPU backend at -O0 (minutes less compile). Bad input (rounds < 1, a ``--show`` file
that is not such a record) is one line on stderr and status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.cli import run_cli

__all__ = ["main", "marks"]

TOY = ["--seeds", "0,2", "--nodes", "100", "--lasa-steps", "2", "--sigma", "0,0.01", "--repeats", "2", "--points", "49",
       "--e2e-steps", "3", "--e2e-arms", "2", "--e2e-points", "49", "--select-arms", "2", "--select-every", "2",
       "--match-arms", "2", "--match-points", "49", "--resamples", "200", "--ff-e2e", "--e2e-ik-iterations", "1",
       "--e2e-timestep", "0.005", "--kinematic", "esl", "--e2e-init", "noise_control"]
VARIANTS = {"ahead": [], "where it starts": ["--no-compile-ahead"]}
# column -> what the timing line starts with (the first such line)
MARKS = {"e2e compiled ahead": "e2e (esl): step compiled ahead", "e2e started": "end to end starts",
         "e2e step 0 done": "end to end step 0:", "ff compiled ahead": "ff_e2e (ff): step compiled ahead",
         "ff e2e done": "ff_end_to_end trained", "report": "report written"}
AHEAD_ONLY = ("e2e compiled ahead", "ff compiled ahead")  # no such line where the steps compile where they start


def marks(timing_lines: list[dict]) -> dict[str, float | None]:
    """Seconds after the start of each :data:`MARKS` line (``None`` where the run has none).

    >>> m = marks([{"at_s": 1.0, "what": "end to end starts from kinematic"}, {"at_s": 2.5, "what": "report written"}])
    >>> m["e2e started"], m["e2e step 0 done"], m["report"]
    (1.0, None, 2.5)
    """
    out = {}
    for col, head in MARKS.items():
        out[col] = next((r["at_s"] for r in timing_lines if r["what"].startswith(head)), None)
    return out


def _run(variant: str, quick: bool) -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if quick:
        env["XLA_FLAGS"] = env.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0"
    with tempfile.TemporaryDirectory() as tmp:
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "studies.arm", "program", "--out", tmp, *TOY, *VARIANTS[variant]],
                           capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            raise RuntimeError(f"{variant}: the program failed ({r.returncode}): {r.stderr[-2000:]}")
        lines = [json.loads(x) for x in (pathlib.Path(tmp) / "timing.jsonl").read_text().splitlines()]
    return dict(variant=variant, wall_s=wall, loadavg_before=load0, loadavg_after=os.getloadavg()[0],
                marks=marks(lines), compile_s=lines[-1]["compile_s"], trace_s=lines[-1]["trace_s"])


def _table(record: dict) -> str:
    cols = list(MARKS)
    rows = ["| variant | round | " + " | ".join(f"{c}, s" for c in cols) + " | load before → after |",
            "|---|---|" + "---|" * len(cols) + "---|"]
    for i, r in enumerate(record["runs"]):
        rows.append(f"| {r['variant']} | {i // len(VARIANTS)} | "
                    + " | ".join("–" if r["marks"].get(c) is None else f"{r['marks'][c]:.1f}" for c in cols)
                    + f" | {r['loadavg_before']:.2f} → {r['loadavg_after']:.2f} |")
    both = [c for c in cols if c not in AHEAD_ONLY]
    med = {v: {c: statistics.median(r["marks"][c] for r in record["runs"] if r["variant"] == v) for c in both}
           for v in VARIANTS}
    a, b = (med[v] for v in VARIANTS)
    rows.append("| ratio ahead ÷ where it starts | median | "
                + " | ".join("" if c in AHEAD_ONLY else f"{a[c] / b[c]:.2f}" for c in cols) + " | |")
    return "\n".join(rows)


def _read(path: str) -> dict:
    try:
        record = json.loads(pathlib.Path(path).read_text())
        assert {r["variant"] for r in record["runs"]} == set(VARIANTS)
        assert all(r["marks"][c] is not None for r in record["runs"] for c in MARKS if c not in AHEAD_ONLY)
    except (OSError, ValueError, KeyError, TypeError, AssertionError):
        raise InvalidConfigError(f"--show {path!r}: not a bench.compile_ahead record") from None
    return record


def _main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m bench.compile_ahead", description=__doc__.split("\n\n")[0])
    p.add_argument("--json", default=None, help="write the record here")
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--show", default=None, help="print a kept record's table")
    a = p.parse_args(argv)
    if a.show:
        print(_table(_read(a.show)))
        return
    if a.rounds < 1:
        raise InvalidConfigError(f"--rounds {a.rounds}: must be >= 1")
    record = dict(machine=f"{os.cpu_count()} CPU cores", quick=a.quick, toy=TOY, runs=[])
    for _ in range(a.rounds):
        for v in VARIANTS:
            record["runs"].append(_run(v, a.quick))
            print(json.dumps(record["runs"][-1]), flush=True)
    if a.json:
        write_json(a.json, record)
    print(_table(record))


def main(argv=None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
