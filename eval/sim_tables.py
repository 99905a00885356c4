"""The tables of ``docs/results/sim.md`` from ``eval.sim`` files alone (no run directory, no simulation).

    python -m eval.sim_tables SIM_EVAL_JSON...
    python -m eval.sim_tables SIM_EVAL_JSON... --base "ESL (kinematic)" --other "ESL (end to end, embed, lr 1e-05)"
        [--sigma 0,0.005,0.01] [--resamples 20000] [--seed 0]

Without ``--base``: one Markdown row per (model, sigma), every file's entry of a model pooled
(:func:`esl_mjx.report.sim_eval.pooled_rows`: one file per seed, or other noise keys). With
``--base``/``--other``: the paired difference per sigma over the files that have it
(:func:`esl_mjx.report.sim_eval.paired_rows`; the same bootstrap as ``eval.paired``), with the
per-seed means pooled over those files. User errors exit with status 2 and one line on stderr.
"""

from __future__ import annotations

import sys

from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parse_floats, parser, run_cli

__all__ = ["main"]


def _main(argv=None) -> None:
    from esl_mjx.report import sim_eval
    from esl_mjx.sim.paired import read_results

    p = parser("eval.sim_tables", __doc__)
    p.add_argument("files", nargs="+", metavar="SIM_EVAL_JSON")
    p.add_argument("--base", default=None)
    p.add_argument("--other", default=None)
    p.add_argument("--sigma", default=None, help="noise levels of the paired table (default: every level of base)")
    p.add_argument("--resamples", type=int, default=20000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if (args.base is None) != (args.other is None):
        raise InvalidConfigError("give both --base and --other, or neither")
    if args.resamples < 100:
        raise InvalidConfigError(f"--resamples must be >= 100, got {args.resamples}")
    results = [read_results(f) for f in args.files]
    if args.base is None:
        print(sim_eval.format_pooled(sim_eval.pooled_rows(results)))
        return
    sigmas = None if args.sigma is None else [f"{s:g}" for s in parse_floats(args.sigma, "--sigma")]
    rows = sim_eval.paired_rows(results, args.base, args.other, sigmas, args.resamples, args.seed)
    print(sim_eval.format_paired(rows, args.base, args.other))


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
