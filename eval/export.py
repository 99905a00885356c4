"""Export a trained run's closed-loop policy step as a ``jax.export`` artifact.

    python -m eval.export --run runs/esl_S --out policy.jaxexport [--batch 1] [--platforms cpu,cuda]

The artifact is ``points, state = step(position, state)`` in LASA units, parameters and reservoir
baked in (:mod:`esl_mjx.learn.export`); ``examples/redraw_exported.py`` redraws the shape from it
with jax and numpy alone. A run without a checkpoint is one line naming it, exit status 2, nothing written.
"""

from __future__ import annotations

import argparse
import sys

import esl_mjx  # noqa: F401  (XLA flags before JAX starts)
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.export import PLATFORMS, export_run
from esl_mjx.run.cli import parser, run_cli

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = parser("eval.export", __doc__, one_line_errors=True)
    p.add_argument("--run", required=True, help="trained run directory (LASA or sim)")
    p.add_argument("--out", required=True, help="the artifact's file name")
    p.add_argument("--batch", type=int, default=1, help="drawings per call (static): 1 for deployment, "
                   "7 to redraw a run's demos with its own rounding")
    p.add_argument("--platforms", default=",".join(PLATFORMS), help="comma-separated: cpu, cuda, rocm, tpu")
    return p


def _main(argv: list[str] | None) -> None:
    args = _parser().parse_args(argv)
    platforms = tuple(s.strip() for s in args.platforms.split(",") if s.strip())
    if not platforms or not set(platforms) <= {"cpu", "cuda", "rocm", "tpu"}:
        raise InvalidConfigError(f"--platforms {args.platforms!r}: a comma-separated list of cpu, cuda, rocm, tpu")
    exported = export_run(args.run, args.out, args.batch, platforms)
    shapes = ", ".join(str(tuple(a.shape)) for a in exported.in_avals[1:])
    print(f"wrote {args.out}: points {tuple(exported.out_avals[0].shape)} per query, state {shapes}, "
          f"platforms {', '.join(exported.platforms)}")


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
