"""Multi-task drawing latency per model (one character: image encoding + closed-loop drawing).

    python -m bench.latency_multi [--shapes paper] [--repeats 20]

Untrained parameters (latency does not depend on their values) of the default
:class:`~esl_mjx.multitask.config.MultiTaskConfig` of each model; times are on whatever
device JAX uses (this CPU by default; ``bash bench/gpu.sh multi`` on a GPU).
Tolerant of JAX 0.10-0.11: it uses only jit, block_until_ready and perf_counter.
"""

from __future__ import annotations

import sys

import jax

from esl_mjx.learn.config import MODELS
from esl_mjx.multitask.evaluation import untrained_latency_ms
from esl_mjx.report.multitask_table import format_latency_table
from esl_mjx.run.cli import parser, run_cli

__all__ = ["main"]


def _main(argv: list[str] | None) -> None:
    p = parser("bench.latency_multi", __doc__)
    p.add_argument("--shapes", default="paper")
    p.add_argument("--repeats", type=int, default=20)
    a = p.parse_args(argv)
    latency = {model: untrained_latency_ms(model, a.shapes, a.repeats) for model in MODELS}
    print(format_latency_table(jax.devices()[0].device_kind, latency))


def main(argv: list[str] | None = None) -> int:
    return run_cli(_main, argv)


if __name__ == "__main__":
    sys.exit(main())
