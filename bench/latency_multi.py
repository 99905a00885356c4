"""Multi-task drawing latency per model (one character: image encoding + closed-loop drawing).

    python -m bench.latency_multi [--shapes paper] [--repeats 20]

Untrained parameters (latency does not depend on their values) of the default
:class:`~esl_mjx.multitask.config.MultiTaskConfig` of each model; times are on whatever
device JAX uses (this CPU by default; ``bash bench/gpu.sh multi`` on a GPU).
Tolerant of JAX 0.10-0.11: it uses only jit, block_until_ready and perf_counter.
"""

from __future__ import annotations

import argparse

import jax

from esl_mjx.learn.config import MODELS
from esl_mjx.multitask.evaluation import untrained_latency_ms
from esl_mjx.report.multitask_table import format_latency_table
from esl_mjx.run.cli import run_cli

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m bench.latency_multi", description=__doc__.splitlines()[0])
    p.add_argument("--shapes", default="paper")
    p.add_argument("--repeats", type=int, default=20)
    a = p.parse_args(argv)
    latency = {model: untrained_latency_ms(model, a.shapes, a.repeats) for model in MODELS}
    print(format_latency_table(jax.devices()[0].device_kind, latency))


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
