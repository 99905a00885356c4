"""Paired comparison of two models scored on the same arms: mean difference and a bootstrap CI.

    python -m eval.paired SIM_EVAL_JSON... --base "ESL (kinematic)" --other "ESL (end to end, embed, lr 1e-05)"
        [--sigma 0.005,0.01] [--resamples 20000] [--seed 0]

Prints one table row per noise level (:mod:`esl_mjx.sim.paired`: the per-arm difference
``other - base`` over arms that met the same noise keys, its percentile-bootstrap CI, the
per-seed means). User errors exit with status 2 and one line on stderr.
"""

from __future__ import annotations


from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parse_floats, parser, run_cli
from esl_mjx.sim import paired

__all__ = ["main"]


def _main(argv=None) -> None:
    p = parser("eval.paired", __doc__)
    p.add_argument("files", nargs="+", metavar="SIM_EVAL_JSON")
    p.add_argument("--base", required=True)
    p.add_argument("--other", required=True)
    p.add_argument("--sigma", default=None, help="noise levels (default: every level of the first file)")
    p.add_argument("--resamples", type=int, default=20000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.resamples < 100:
        raise InvalidConfigError(f"--resamples must be >= 100, got {args.resamples}")
    if args.sigma is None:
        sigmas = paired.levels(args.files[0], args.base)
    else:
        sigmas = [f"{s:g}" for s in parse_floats(args.sigma, "--sigma")]
    print(paired.HEADER)
    for sigma in sigmas:
        a, b, sa, sb = paired.load_pairs(args.files, args.base, args.other, sigma)
        print(paired.format_row(sigma, paired.paired_difference(a, b, args.resamples, args.seed), sa, sb))


def main(argv=None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
