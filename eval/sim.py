"""Evaluate trained runs deployed on the simulated Panda under joint noise.

    python -m eval.sim --runs DIR... --shape S --noise 0,0.005,0.01,0.02,0.05 --workdir OUT
        [--repeats 4] [--points 1000] [--model-xml PATH] [--seed 0]
    python -m eval.sim --merge SIM_EVAL_JSON... --shape S --workdir OUT

Each run directory (``train.lasa`` or ``train.sim``) is labelled by its model and mode
(``ESL (kinematic)``, ``ESL (end to end, ...)``, ``FF``, ``FF + Ens``, ``ESN``); runs with the
same label (seeds) are pooled (:func:`esl_mjx.sim.evaluation.evaluate_runs`). Writes
``OUT/sim_eval.json`` (label -> sigma -> stats) and ``OUT/sim_robustness.png`` (Fréchet vs sigma,
one curve per label), both atomically. User errors exit with status 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.run.cli import parse_floats, parser, run_cli

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = parser("eval.sim", __doc__)
    p.add_argument("--runs", nargs="+", default=None)
    p.add_argument("--merge", nargs="+", default=None, metavar="SIM_EVAL_JSON",
                   help="instead of --runs: combine earlier sim_eval.json files (same shape, noise, points)")
    p.add_argument("--shape", required=True)
    p.add_argument("--noise", default="0,0.005,0.01,0.02,0.05")
    p.add_argument("--workdir", required=True)
    p.add_argument("--repeats", type=int, default=4)
    p.add_argument("--points", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--model-xml", default=None)
    return p


def _main(argv: list[str] | None) -> None:
    args = _parser().parse_args(argv)
    from esl_mjx.data.lasa import resolve_name
    from esl_mjx.sim import evaluation

    shape, noise = resolve_name(args.shape), parse_floats(args.noise, "--noise")
    if (args.runs is None) == (args.merge is None):
        raise InvalidConfigError("give exactly one of --runs and --merge")
    if args.merge:
        res, noise = evaluation.merge_results(args.merge, shape)
    else:
        from esl_mjx.sim import writer
        from esl_mjx.sim.programs import SimPrograms

        programs = SimPrograms(writer.build_writer(args.model_xml))  # one compile per architecture
        res = evaluation.evaluate_runs(args.runs, shape, noise, args.repeats, args.points, programs, args.seed)
    evaluation.write_evaluation(args.workdir, shape, noise, args.repeats, args.points, res)
    for label, entry in res.items():
        print(f"{label:20s} " + "  ".join(f"σ={k}: {evaluation.format_level(v)}" for k, v in entry.items()
                                          if isinstance(v, dict)))


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
