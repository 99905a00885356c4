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
average before and after each benchmark (``load``, ``load_after``: a shared machine's times are upper bounds;
read the ratios).
``--only NAME --args "..."`` runs that one benchmark with these arguments instead of its own.
"""

from __future__ import annotations

import pathlib
import shlex
import sys
import time

from bench.records import header, row
from bench.runner import Benchmark, has_gpu, missing, run_benchmark
from esl_mjx.run.cli import parser, run_cli

__all__ = ["BENCHMARKS", "main"]


BENCHMARKS: tuple[Benchmark, ...] = (
    Benchmark("metrics", ("--oracle-pairs", "5"), (), ("similaritymeasures",)),
    Benchmark("matvec", ("--quick",), ()),
    Benchmark("ridge", ("--quick",), ()),
    Benchmark("ridge_lambdas", ("--quick",), ()),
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


def _print_tables(record: dict) -> None:
    print(f"# bench.run on {record['machine']} ({record['date']})")
    for b in record["benchmarks"]:
        load = f", load {b['load']}" if b.get("load") is not None else ""
        load += f" -> {b['load_after']}" if b.get("load_after") is not None else ""
        print(f"\n== {b['name']} ({b['status']}, {b['seconds']} s{load}): {b['command']}")
        if not b["tables"]:
            print(b.get("tail", ""))
        for t in b["tables"]:
            print(header(t["header"]))
            for r in t["rows"]:
                print(row(r))
            print()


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
    gpu = has_gpu()
    rows, record = [], []
    for b in BENCHMARKS:
        if only and b.name not in only:
            continue
        reason = missing(b, gpu)
        if reason:
            rows.append((b.name, "skipped", "", reason))
            continue
        own = shlex.split(args.args) if args.args is not None else b.quick if args.quick else b.full
        record.append(run_benchmark(b, own, args.timeout, args.tail, out))
        r = record[-1]
        rows.append((b.name, r["status"], str(r["seconds"]), r["command"]))
        print(f"[bench.run] {b.name}: {r['status']} in {r['seconds']} s", file=sys.stderr, flush=True)
    print(f"{'benchmark':<18}{'status':<10}{'seconds':>8}  command / reason")
    for name, status, sec, what in rows:
        print(f"{name:<18}{status:<10}{sec:>8}  {what}")
    print()
    print("\n\n".join(f"== {r['name']} ({r['status']})\n{r['tail']}" for r in record))
    if args.json:
        from esl_mjx.learn.evaluation import device_name
        from esl_mjx.run.atomic_write import write_json

        write_json(args.json, {"machine": device_name(), "date": time.strftime("%Y-%m-%d"),
                               "gpu": gpu, "benchmarks": record})
    return 0 if all(r[1] in ("ok", "skipped") for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
