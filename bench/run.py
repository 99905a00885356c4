"""Runs every benchmark this machine can run and prints their tables: ``python -m bench.run [--quick]``.

Each benchmark is its own module under ``bench/`` with a ``main(argv)`` that prints a table
comparing ours with a reference *in the same run*. This runner starts each in a fresh
process (so one benchmark's compile cache, memory or crash cannot touch another), with a
time limit, writes each one's full output to ``--out DIR/<name>.txt`` and prints a summary
table followed by every benchmark's own table. A benchmark whose requirement is missing here
(a GPU, ReservoirPy) is listed as skipped, with the reason.

Record the figures in ``docs/benchmarks.md`` with the machine named. ``--json FILE`` also writes
every benchmark's status and its Markdown tables as data (``{"machine", "date", "benchmarks":
[{"name", "status", "seconds", "command", "tables": [{"header", "rows"}], "tail"}]}``; ``tail``: the
last ``--tail`` lines, for benchmarks that print plain-text tables), and ``--read FILE`` prints
them again: the data behind the tables of ``docs/benchmarks.md``. Each record keeps the 1-minute load
average before each benchmark (``load``: a shared machine's times are upper bounds; read the ratios).
``--only NAME --args "..."`` runs that one benchmark with these arguments instead of its own.
"""

from __future__ import annotations

import importlib.util
import os
import pathlib
import shlex
import signal
import subprocess
import sys
import time
from typing import NamedTuple

from esl_mjx.run.cli import parser, run_cli

__all__ = ["Benchmark", "BENCHMARKS", "markdown_tables", "run_group", "main"]


class Benchmark(NamedTuple):
    name: str  # module bench.<name>
    quick: tuple[str, ...]  # arguments for --quick
    full: tuple[str, ...]  # arguments otherwise
    needs: tuple[str, ...] = ()  # importable modules, or "gpu"


BENCHMARKS: tuple[Benchmark, ...] = (
    Benchmark("metrics", ("--oracle-pairs", "5"), (), ("similaritymeasures",)),
    Benchmark("matvec", ("--quick",), ()),
    Benchmark("ridge", ("--quick",), ()),
    Benchmark("latency", ("--quick",), ()),
    Benchmark("bandwidth", ("--quick",), ()),
    Benchmark("train_step", ("--quick",), ()),
    Benchmark("latency_multi", ("--repeats", "5"), ()),
    Benchmark("esn_reservoirpy", ("--quick",), (), ("reservoirpy",)),
    Benchmark("sim", ("--quick",), ()),
    Benchmark("sim_grad", ("--quick",), ()),
    Benchmark("sim_throughput", ("--quick",), ()),
    Benchmark("control_step", ("--quick",), ()),
)


def _has_gpu() -> bool:
    try:
        out = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=20)
        return out.returncode == 0 and "GPU" in out.stdout
    except (OSError, subprocess.TimeoutExpired):
        return False


def _missing(b: Benchmark, gpu: bool) -> str | None:
    if not (pathlib.Path(__file__).parent / f"{b.name}.py").is_file():
        return f"bench/{b.name}.py not present"
    for need in b.needs:
        if need == "gpu" and not gpu:
            return "needs a GPU"
        if need != "gpu" and importlib.util.find_spec(need) is None:
            return f"needs {need} (not installed here)"
    return None


def _table_of(output: str, lines: int) -> str:
    """The benchmark's own table: its last ``lines`` non-empty lines."""
    kept = [ln for ln in output.splitlines() if ln.strip()]
    return "\n".join(kept[-lines:])


def markdown_tables(text: str) -> list[dict]:
    r"""The Markdown tables in ``text``: runs of ``|``-lines with a ``|---`` separator second.

    >>> markdown_tables("x\n| a | b |\n|---|---|\n| 1 | 2 |\ny")
    [{'header': ['a', 'b'], 'rows': [['1', '2']]}]
    """
    tables, block = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            block.append([c.strip() for c in line.strip().strip("|").split("|")])
            continue
        if len(block) >= 2 and set("".join(block[1])) <= set("-: "):
            tables.append({"header": block[0], "rows": block[2:]})
        block = []
    return tables


def _load() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def _print_tables(record: dict) -> None:
    print(f"# bench.run on {record['machine']} ({record['date']})")
    for b in record["benchmarks"]:
        load = f", load {b['load']}" if b.get("load") is not None else ""
        print(f"\n== {b['name']} ({b['status']}, {b['seconds']} s{load}): {b['command']}")
        if not b["tables"]:
            print(b.get("tail", ""))
        for t in b["tables"]:
            print("| " + " | ".join(t["header"]) + " |")
            print("|---" * len(t["header"]) + "|")
            for r in t["rows"]:
                print("| " + " | ".join(r) + " |")
            print()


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


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


def _main(argv: list[str] | None = None) -> int:
    p = parser("bench.run", __doc__)
    p.add_argument("--quick", action="store_true", help="small sizes: minutes, not the full figures")
    p.add_argument("--only", default="", help="comma-separated benchmark names")
    p.add_argument("--out", default="runs/bench", help="folder for each benchmark's full output")
    p.add_argument("--timeout", type=float, default=900.0, help="seconds per benchmark")
    p.add_argument("--tail", type=int, default=14, help="lines of each benchmark's table to print")
    p.add_argument("--json", default=None, help="also write every benchmark's tables here (JSON)")
    p.add_argument("--read", default=None, help="print the tables of a --json file (runs nothing)")
    p.add_argument("--args", default=None, help="with --only NAME: this benchmark's arguments instead of its own")
    args = p.parse_args(argv)
    if args.read:
        from esl_mjx.run.run_dir import read_json

        _print_tables(read_json(args.read))
        return 0
    only = {n for n in args.only.split(",") if n}
    unknown = sorted(only - {b.name for b in BENCHMARKS})
    if unknown or not args.timeout > 0 or (args.args is not None and len(only) != 1):
        from esl_mjx.errors import InvalidConfigError

        raise InvalidConfigError(f"--only: unknown benchmark {', '.join(unknown)}; valid: "
                                 f"{', '.join(b.name for b in BENCHMARKS)}" if unknown
                                 else f"--timeout must be > 0, got {args.timeout}" if not args.timeout > 0
                                 else "--args needs exactly one benchmark in --only")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    gpu = _has_gpu()
    rows, tables, record = [], [], []
    for b in BENCHMARKS:
        if only and b.name not in only:
            continue
        reason = _missing(b, gpu)
        if reason:
            rows.append((b.name, "skipped", "", reason))
            continue
        own = shlex.split(args.args) if args.args is not None else b.quick if args.quick else b.full
        cmd = [sys.executable, "-m", f"bench.{b.name}", *own]
        load = _load()
        t0 = time.perf_counter()
        code, text = run_group(cmd, args.timeout)
        status = "timeout" if code is None else "ok" if code == 0 else f"exit {code}"
        seconds = time.perf_counter() - t0
        (out / f"{b.name}.txt").write_text(text)
        rows.append((b.name, status, f"{seconds:.0f}", " ".join(cmd[2:])))
        record.append({"name": b.name, "status": status, "seconds": round(seconds), "load": load,
                       "command": " ".join(cmd[2:]),
                       "tables": markdown_tables(text), "tail": _table_of(text, args.tail)})
        tables.append(f"== {b.name} ({status})\n{_table_of(text, args.tail)}")
        print(f"[bench.run] {b.name}: {status} in {seconds:.0f} s", file=sys.stderr, flush=True)
    print(f"{'benchmark':<18}{'status':<10}{'seconds':>8}  command / reason")
    for name, status, sec, what in rows:
        print(f"{name:<18}{status:<10}{sec:>8}  {what}")
    print()
    print("\n\n".join(tables))
    if args.json:
        from esl_mjx.learn.evaluation import device_name
        from esl_mjx.run.atomic_write import write_json

        write_json(args.json, {"machine": device_name(), "date": time.strftime("%Y-%m-%d"),
                               "gpu": gpu, "benchmarks": record})
    return 0 if all(r[1] in ("ok", "skipped") for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
