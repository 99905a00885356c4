"""How closely an exported policy redraws its run: the largest difference, per run and batch.

    python -m eval.export_check --runs DIR... [--batches 1,7] [--json FILE]   # export, redraw, measure
    python -m eval.export_check --data FILE                                   # the table of a record

The redraw is ``examples/redraw_exported.py``'s own (:mod:`esl_mjx.report.export_check`).
"""

from __future__ import annotations

import importlib.util
import pathlib

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.run_dir import read_policy_config
from esl_mjx.report.export_check import check_run, format_table
from esl_mjx.run.cli import emit, parse_ints, parser, run_cli
from esl_mjx.run.run_dir import read_json

__all__ = ["load_example", "main"]

EXAMPLE = pathlib.Path(__file__).resolve().parents[1] / "examples" / "redraw_exported.py"


def load_example():
    """``examples/redraw_exported.py``, imported by path (a script, not a package module)."""
    spec = importlib.util.spec_from_file_location("redraw_exported", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _main(argv: list[str] | None) -> None:
    p = parser("eval.export_check", __doc__)
    p.add_argument("--runs", nargs="+", default=None, help="trained LASA run directories")
    p.add_argument("--batches", default="1,7", help="comma-separated export batches")
    p.add_argument("--json", default=None, help="write the records here")
    p.add_argument("--data", default=None, help="print the table of a file written by --json")
    a = p.parse_args(argv)
    if (a.runs is None) == (a.data is None):
        raise InvalidConfigError("give --runs DIR... (to measure) or --data FILE (to print), not both")
    if a.data is not None:
        print(format_table(read_json(a.data)["records"]))
        return
    batches = tuple(parse_ints(a.batches, "--batches", lo=1))
    for d in a.runs:  # every run readable and drawn before any compute
        read_policy_config(d)
        if not (pathlib.Path(d) / "rollouts.npz").is_file():
            raise InvalidConfigError(f"--runs {d!r} has no rollouts.npz: a finished run draws its demos there")
    ex = load_example()
    records = [check_run(d, b, ex.load, ex.redraw) for d in a.runs for b in batches]
    emit({"records": records}, a.json, lambda r: format_table(r["records"]))


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
