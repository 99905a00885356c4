"""The paper's Table 2 beside ours, the all-30 and held-out numbers, and overlay grids.

    python -m eval.table_multi --runs DIR [--out docs/results/multitask.md] [--figures docs/multitask]
    python -m eval.table_multi --data docs/data/multitask/*.json      # Table 2 on both protocols
    python -m eval.table_multi --data FILE... --floor docs/data/heldout_floor.json   # + no-model rows held out
    python -m eval.table_multi --data A.json:esl,esn B.json       # only the ESL's and ESN's runs of A.json
    python -m eval.table_multi --gather DIR --json FILE               # DIR's runs -> one small JSON

``--runs`` reads every ``DIR/<shapes>_<model>_s<seed>/metrics.json`` written by
:mod:`train.lasa_multi` (or :mod:`train.lasa_multi_sweep`), prints Table 2 and, with
``--out``, writes the Markdown report and one PNG overlay grid per (shape set, model):
each character's seven demos (grey) under the model's closed-loop drawings (colour).
``--gather`` keeps a few numbers of every run under DIR (each held-out fold its own record) in one
JSON; ``--data`` prints Table 2 on both protocols from such files (the ESL warm start's row is each
ESL run's own warm start, scored on the same demos) and whether the held-out bar is met.
The tables and the report are :mod:`esl_mjx.report.multitask_table` and :mod:`esl_mjx.report.multitask_protocols`.
"""

from __future__ import annotations

import sys

from esl_mjx.errors import InvalidConfigError
from esl_mjx.report.multitask_protocols import gather_runs, protocols_text, read_gathered
from esl_mjx.report.multitask_table import load_runs, table2_text, write_report
from esl_mjx.run.atomic_write import write_json
from esl_mjx.run.cli import parser, run_cli
from esl_mjx.run.run_dir import read_json

__all__ = ["main"]


def _main(argv: list[str] | None) -> None:
    p = parser("eval.table_multi", __doc__)
    p.add_argument("--runs", default="runs/multi")
    p.add_argument("--out", default=None, help="write the Markdown report here (e.g. docs/results/multitask.md)")
    p.add_argument("--figures", default="docs/multitask", help="folder of the overlay PNGs")
    p.add_argument("--data", nargs="+", default=None,
                   help="gathered JSON files (FILE:esl,esn: only those models' runs of FILE): Table 2 on both protocols")
    p.add_argument("--floor", default=None, help="with --data: a studies.heldout_floor file; adds the no-model rows")
    p.add_argument("--gather", default=None, help="a folder of runs to gather into --json")
    p.add_argument("--json", default=None, help="where --gather writes")
    a = p.parse_args(argv)
    if a.floor is not None and a.data is None:
        raise InvalidConfigError(f"--floor {a.floor!r} needs --data")
    if a.gather is not None:
        recs = gather_runs(a.gather)
        if a.json and not recs:  # an empty record would read as "nothing run" in every table made from it
            raise InvalidConfigError(f"--gather {a.gather!r} holds no finished run (no metrics.json below it, "
                                     f"symbolic links not followed); nothing written to {a.json!r}")
        if a.json:
            write_json(a.json, {"runs": recs})
        print(protocols_text(recs) if recs else f"no finished runs under {a.gather}")
        return
    if a.data is not None:
        print(protocols_text(read_gathered(a.data), None if a.floor is None else read_json(a.floor)))
        return
    print(table2_text(load_runs(a.runs)))
    if a.out:
        write_report(a.runs, a.out, a.figures)
        print(f"wrote {a.out} and overlays under {a.figures}")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
