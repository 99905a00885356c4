"""Evaluating a multi-task model: closed-loop drawings of every shape, metrics, latency.

Every (shape, demo) pair is drawn from that demo's start point in one batched
:func:`~esl_mjx.learn.rollout.rollout` (positions (S, D, 2), task inputs (S, 1, k)) and
compared with that demo: discrete Fréchet, velocity DTW and mean squared jerk, each with
the shape's own ``dt``. The noise sweep repeats the drawing with Gaussian noise on the
fed-back position (as the single-task run does). Latency is the wall time of one whole
drawing of one character, image encoding included, on whatever device JAX runs on.

The two dynamics probes of the single-task runs (:mod:`esl_mjx.learn.evaluation`), here for
demos (S, D, T, 2) whose policy takes the task inputs (S, 1, k) that broadcast against
positions (S, D, 2): :func:`start_perturbation` (starts displaced on circles) and
:func:`convergence` (the drawing continued to twice the demo's length).
"""

from __future__ import annotations

import functools
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from esl_mjx.data import character_image, lasa, metrics
from esl_mjx.data.windows import fit_normaliser
from esl_mjx.learn.config import RunConfig
from esl_mjx.learn.protocol import start_offsets
from esl_mjx.learn.evaluation import convergence_stats
from esl_mjx.learn.rollout import n_queries, rollout
from esl_mjx.models.policy import Params, Policy
from esl_mjx.multitask.config import MultiTaskConfig
from esl_mjx.multitask.model import init_multitask, make_multitask_policy, task_inputs

__all__ = ["make_params", "draw", "score", "evaluate_drawings", "start_perturbation", "convergence",
           "drawing_latency_ms", "untrained_latency_ms"]

_frechet = jax.jit(jax.vmap(jax.vmap(metrics.frechet)))  # (S, D, n, 2) x (S, D, m, 2) -> (S, D)
_dtw_velocity = jax.jit(jax.vmap(metrics.dtw_velocity, in_axes=(0, 0, None)))  # (D, n, 2) x (D, m, 2) -> (D,)
_jerk = jax.jit(jax.vmap(metrics.mean_squared_jerk, in_axes=(0, None)))  # (D, n, 2) -> (D,)


@functools.cache
def _draw_fn(policy: Policy, queries: int):
    """One jitted drawing function per (policy, length): repeated draws never recompile."""
    return jax.jit(lambda p, s, k, n: rollout(policy, p, s, queries, k, n))


def make_params(name: str, graphdef: nnx.GraphDef, trainable, fixed, norm, images: jax.Array) -> Params:
    """Policy params with the task inputs (S, 1, k) computed once from ``images`` (S, H, H, 1)."""
    model = nnx.merge(graphdef, trainable, fixed)
    return {"trainable": trainable, "fixed": fixed, "norm": norm, "task": task_inputs(name, model, images)}


def draw(policy: Policy, params: Params, starts: jax.Array, demo_len: int = 1000,
         key: jax.Array | None = None, noise: float = 0.0) -> jax.Array:
    """Drawings (S, D, 1 + Q·stride, 2) from starts (S, D, 2); jitted per policy."""
    fn = _draw_fn(policy, n_queries(demo_len, policy.stride))
    return fn(params, jnp.asarray(starts, jnp.float32), key if key is not None else jax.random.key(0),
              jnp.float32(noise))


def score(pred: np.ndarray, demos: np.ndarray, shapes: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Per (shape, demo) Fréchet, velocity DTW and jerk (S, D) in dataset units."""
    pred, demos = jnp.asarray(pred), jnp.asarray(demos)
    fr = np.asarray(_frechet(pred, demos))
    dtw, jerk = np.zeros(fr.shape), np.zeros(fr.shape)
    for i, s in enumerate(shapes):
        dt = jnp.float32(lasa.load(s).dt)
        dtw[i] = np.asarray(_dtw_velocity(pred[i], demos[i], dt))
        jerk[i] = np.asarray(_jerk(pred[i], dt))
    return {"frechet": fr, "dtw_velocity": dtw, "jerk": jerk}


def evaluate_drawings(policy: Policy, params: Params, demos: np.ndarray, shapes: tuple[str, ...],
                      noise_scales=(0.0,), noise_repeats: int = 1, seed: int = 0) -> dict[str, Any]:
    """Draws every demo of ``demos`` (S, D, T, 2) from its start; metrics and the noise sweep."""
    starts = demos[:, :, 0]
    pred = np.asarray(draw(policy, params, starts, demos.shape[2]))
    out = score(pred, demos, shapes)
    sweep = {}
    for scale in noise_scales:
        vals = []
        for r in range(noise_repeats if scale > 0 else 0):
            key = jax.random.fold_in(jax.random.key(seed), r)
            noisy = draw(policy, params, starts, demos.shape[2], key, scale)
            vals.append(float(np.asarray(_frechet(noisy, jnp.asarray(demos))).mean()))
        sweep[str(scale)] = float(np.mean(vals)) if vals else float(out["frechet"].mean())
    return {"pred": pred, **out, "noise_sweep": sweep}


def start_perturbation(policy: Policy, params: Params, demos: np.ndarray, radii=(2.0, 5.0),
                       n_angles: int = 8) -> dict[str, float]:
    """``{radius: mean Fréchet}`` over every (shape, demo) of ``demos`` (S, D, T, 2) and every one of
    ``n_angles`` offsets ``r (cos 2πj/n, sin 2πj/n)`` of its start (dataset units), each drawing
    scored against its own demo."""
    demos = jnp.asarray(demos, jnp.float32)
    out = {}
    for r in radii:
        vals = [_frechet(draw(policy, params, demos[:, :, 0] + jnp.asarray(o), demos.shape[2]), demos)
                for o in start_offsets((r,), n_angles)]
        out[str(float(r))] = float(jnp.mean(jnp.stack(vals)))
    return out


def convergence(policy: Policy, params: Params, demos: np.ndarray, tol: float = 1.0) -> dict[str, Any]:
    """Does the drawing stop at the demo's end? Each (shape, demo) of ``demos`` (S, D, T, 2) drawn
    from its start to twice the demo's length (``n_queries(2T, stride)`` queries).

    ``final_distance`` = |p_last - g| (g the demo's end point; per demo (S, D)); ``path_after_reaching``
    = Σ |p_{j+1} - p_j| from the first point within ``tol`` of g to the end (over the demos that get
    there); ``reached_fraction`` of demos that get within ``tol`` at all. The statistics are those of
    :func:`esl_mjx.learn.evaluation.convergence`, which draws (D, T, 2) demos without task inputs.
    """
    demos = np.asarray(demos, np.float32)
    s, d = demos.shape[:2]
    pred = np.asarray(draw(policy, params, demos[:, :, 0], 2 * demos.shape[2]), np.float64)  # (S, D, >= 2T, 2)
    c = convergence_stats(pred.reshape(s * d, *pred.shape[2:]), demos[:, :, -1].reshape(s * d, -1), tol)
    return {**c, "final_distance_per_demo": np.reshape(c["final_distance_per_demo"], (s, d)).tolist()}


def drawing_latency_ms(policy: Policy, name: str, graphdef: nnx.GraphDef, trainable, fixed, norm,
                       image: jax.Array, start: jax.Array, repeats: int = 20) -> dict[str, float]:
    """Median and min wall time (ms) of one drawing of one character: encode + 21 queries.

    ``image`` (1, H, H, 1), ``start`` (2,). Compiled once before timing; results are
    blocked on, so the time is the device's, not the dispatch's.
    """
    q = n_queries(1000, policy.stride)

    def one(trainable, fixed, norm, image, start):
        params = make_params(name, graphdef, trainable, fixed, norm, image)
        return rollout(policy, params, start[None, None], q)  # (1, 1, 1 + Q·stride, 2)

    fn = jax.jit(one)
    jax.block_until_ready(fn(trainable, fixed, norm, image, start))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(trainable, fixed, norm, image, start))
        times.append((time.perf_counter() - t) * 1e3)
    return {"median_ms": float(np.median(times)), "min_ms": float(np.min(times)), "repeats": repeats}


def untrained_latency_ms(model: str, shapes: str | tuple[str, ...] = "paper", repeats: int = 20) -> dict[str, float]:
    """:func:`drawing_latency_ms` of a fresh ``model`` of the default :class:`MultiTaskConfig` on
    ``shapes``, drawing the first shape's first demo (latency does not depend on the parameters)."""
    cfg = MultiTaskConfig(shapes=shapes, run=RunConfig(model=model))
    g, tr, fx = init_multitask(cfg)
    demos = lasa.load(cfg.shapes[0]).pos
    image = jnp.asarray(character_image.character_images(cfg.shapes[:1], cfg.image_size))
    return drawing_latency_ms(make_multitask_policy(cfg, g), model, g, tr, fx, fit_normaliser(demos), image,
                              jnp.asarray(demos[0, 0], jnp.float32), repeats)
