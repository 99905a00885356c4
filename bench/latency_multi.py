"""Multi-task drawing latency per model (one character: image encoding + closed-loop drawing).

    python -m bench.latency_multi [--shapes paper] [--repeats 20]

Untrained parameters (latency does not depend on their values); times are on whatever
device JAX uses (this CPU by default; the lead runs the same script on the GPU).
Tolerant of JAX 0.10-0.11: it uses only jit, block_until_ready and perf_counter.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

from esl_mjx.data import character_image, lasa
from esl_mjx.multitask import model as mt
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.evaluation import drawing_latency_ms
from esl_mjx.learn.config import MODELS
from esl_mjx.data.windows import fit_normaliser
from esl_mjx.run.cli import run_cli
from eval.table_multi import MODEL_NAMES, PAPER_TABLE2

__all__ = ["measure", "main"]


def measure(shapes: str = "paper", repeats: int = 20, models=MODELS) -> dict[str, dict[str, float]]:
    """{model: {"median_ms", "min_ms", "repeats"}} for one drawing of the first shape."""
    out = {}
    for model in models:
        cfg = MultiTaskConfig(model=model, shapes=shapes)
        g, tr, fx = mt.init_multitask(cfg)
        demos = lasa.load(cfg.shapes[0]).pos
        image = jnp.asarray(character_image.character_images(cfg.shapes[:1], cfg.image_size))
        out[model] = drawing_latency_ms(mt.make_multitask_policy(cfg, g), model, g, tr, fx, fit_normaliser(demos),
                                        image, jnp.asarray(demos[0, 0], jnp.float32), repeats)
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m bench.latency_multi", description=__doc__.splitlines()[0])
    p.add_argument("--shapes", default="paper")
    p.add_argument("--repeats", type=int, default=20)
    a = p.parse_args(argv)
    res = measure(a.shapes, a.repeats)
    print(f"device: {jax.devices()[0].device_kind}")
    print("| model | paper (ms) | ours median (ms) | ours min (ms) |\n|---|---|---|---|")
    for model, r in res.items():
        print(f"| {MODEL_NAMES[model]} | {PAPER_TABLE2[model][1]:.2f} | {r['median_ms']:.2f} | {r['min_ms']:.2f} |")


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
