"""Closed-loop evaluation of a policy on a shape's demos: precision, smoothness, latency, robustness.

For every demo the policy draws from the demo's start point (:mod:`esl_mjx.learn.rollout`) and
the drawing is compared with the demo: discrete Fréchet distance (per demo), mean squared
jerk, DTW distance of velocity profiles; the noise sweep repeats the Fréchet evaluation
with Gaussian noise on the fed-back position at every query. Latency is the wall time of
one whole compiled drawing at batch 1 (median of repeats after a warm-up call), on the
device named in the result.

Two scores probe the dynamics beyond the demo's own start (both optional):
:func:`start_perturbation` draws from starts displaced by ``r (cos φ, sin φ)`` and scores the
drawing against the demo, as the stable-dynamics literature tests; :func:`convergence`
continues the drawing to twice the demo's length and asks whether it stops at the demo's end
point — the limitation the paper states (its model may not stop once the character is drawn).
"""

from __future__ import annotations

import time
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.data import metrics
from esl_mjx.models.policy import Params, Policy
from esl_mjx.learn.protocol import start_offsets
from esl_mjx.learn.rollout import make_rollout, n_queries

__all__ = ["device_name", "median_ms", "evaluate", "evaluate_as_configured", "start_perturbation", "convergence",
           "convergence_stats"]


def device_name() -> str:
    """E.g. ``'cpu (2 cores)'`` or ``'NVIDIA H100 80GB HBM3'``."""
    import os
    d = jax.devices()[0]
    if d.platform == "cpu":
        return f"cpu ({os.cpu_count()} cores)"
    return getattr(d, "device_kind", d.platform)


def median_ms(fn: Callable, *args, repeats: int = 50) -> float:
    """Median wall time (ms) of ``fn(*args)`` to completion, after one warm-up call."""
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times))


def _curve_metrics(pred: jax.Array, demo: jax.Array, dt: float):
    return (jax.vmap(metrics.frechet)(pred, demo), jax.vmap(lambda p: metrics.mean_squared_jerk(p, dt))(pred),
            jax.vmap(lambda p, d: metrics.dtw_velocity(p, d, dt))(pred, demo))


_curve_metrics_jit = jax.jit(_curve_metrics, static_argnums=2)
_frechet_batch = jax.jit(jax.vmap(metrics.frechet))  # one of each per process: evaluate runs often


def evaluate_as_configured(policy: Policy, params: Params, demos: np.ndarray, dt: float, ev, seed: int = 0
                           ) -> tuple[dict[str, Any], np.ndarray]:
    """:func:`evaluate` with every probe of an :class:`~esl_mjx.learn.config.EvaluationConfig` ``ev``: what a
    run's ``metrics.json`` scores (a trained policy's, or a template's)."""
    return evaluate(policy, params, demos, dt, noise_scales=ev.noise_scales, noise_repeats=ev.noise_repeats,
                    latency_repeats=ev.latency_repeats, seed=seed, start_radii=ev.start_radii,
                    start_angles=ev.start_angles, convergence_tol=ev.convergence_tol, push_radii=ev.push_radii,
                    push_angles=ev.push_angles)


def start_perturbation(policy: Policy, params: Params, demos: np.ndarray, radii=(2.0, 5.0),
                       n_angles: int = 8) -> dict[str, float]:
    """``{radius: mean Fréchet}`` of drawings from each demo's start displaced by ``n_angles``
    offsets on a circle of that radius (dataset units), each scored against its demo."""
    demos = jnp.asarray(demos, jnp.float32)
    draw = make_rollout(policy, n_queries(demos.shape[1], policy.stride), noisy=False)
    out = {}
    for r in radii:
        vals = [_frechet_batch(draw(params, demos[:, 0] + jnp.asarray(o)), demos)
                for o in start_offsets((r,), n_angles)]
        out[str(float(r))] = float(jnp.mean(jnp.stack(vals)))
    return out


def convergence(policy: Policy, params: Params, demos: np.ndarray, tol: float = 1.0) -> dict[str, Any]:
    """Does the drawing stop at the demo's end? Drawn from each demo's start to twice its length:

    ``final_distance`` = |p_last - g| (g the demo's end point); ``path_after_reaching`` = the path
    length Σ |p_{j+1} - p_j| from the first point within ``tol`` of g to the end (0 for a drawing
    that stops there; over the demos that reach g); ``reached_fraction`` of demos that get within
    ``tol`` at all.
    """
    demos = np.asarray(demos, np.float32)
    draw = make_rollout(policy, n_queries(2 * demos.shape[1], policy.stride), noisy=False)
    return convergence_stats(np.asarray(draw(params, jnp.asarray(demos[:, 0]))), demos[:, -1], tol)


def convergence_stats(pred: np.ndarray, goal: np.ndarray, tol: float = 1.0) -> dict[str, Any]:
    """The statistics of :func:`convergence` for drawings ``pred`` (D, T2, 2) and end points ``goal`` (D, 2).

    >>> p = np.array([[[3.0, 0.0], [1.5, 0.0], [0.5, 0.0], [0.0, 0.0]]])
    >>> c = convergence_stats(p, np.zeros((1, 2)))
    >>> c["final_distance_mean"], c["path_after_reaching_mean"], c["reached_fraction"]
    (0.0, 0.5, 1.0)
    """
    pred = np.asarray(pred, np.float64)
    dist = np.linalg.norm(pred - np.asarray(goal, np.float64)[:, None], axis=-1)  # (D, T2)
    seg = np.linalg.norm(np.diff(pred, axis=1), axis=-1)  # (D, T2 - 1)
    reached = (dist < tol).any(axis=1)
    first = np.argmax(dist < tol, axis=1)
    after = [float(seg[i, first[i]:].sum()) for i in range(len(pred)) if reached[i]]
    return {"final_distance_mean": float(dist[:, -1].mean()), "final_distance_per_demo": dist[:, -1].tolist(),
            "path_after_reaching_mean": float(np.mean(after)) if after else None,
            "reached_fraction": float(reached.mean()), "tolerance": float(tol), "points": int(pred.shape[1])}


def evaluate(policy: Policy, params: Params, demos: np.ndarray, dt: float, *, noise_scales=(0.0,),
             noise_repeats: int = 3, latency_repeats: int = 50, seed: int = 0, start_radii=(),
             start_angles: int = 8, convergence_tol: float | None = None, push_radii=(),
             push_angles: int = 8) -> tuple[dict[str, Any], np.ndarray]:
    """Metrics dict (see module doc) and the noise-free drawings (D, T', 2) in dataset units.

    ``start_radii`` non-empty adds ``start_perturbation``; ``convergence_tol`` adds ``convergence``;
    ``push_radii`` non-empty adds ``push`` (:func:`esl_mjx.learn.push.push_metrics`).
    """
    demos = jnp.asarray(demos, jnp.float32)  # (D, T, 2)
    q = n_queries(demos.shape[1], policy.stride)
    draw = make_rollout(policy, q, noisy=False)
    pred = draw(params, demos[:, 0])  # (D, 1 + q*stride, 2)
    fr, jerk, dtwv = _curve_metrics_jit(pred, demos, dt)
    latency = median_ms(draw, params, demos[:1, 0], repeats=latency_repeats)

    noisy = make_rollout(policy, q)
    sweep = {}
    for i, scale in enumerate(noise_scales):
        keys = jax.random.split(jax.random.fold_in(jax.random.key(seed), i), noise_repeats)
        vals = [_frechet_batch(noisy(params, demos[:, 0], k, jnp.float32(scale)), demos) for k in keys]
        sweep[str(float(scale))] = float(jnp.mean(jnp.stack(vals)))
    result = {
        "frechet_mean": float(fr.mean()), "frechet_per_demo": np.asarray(fr).tolist(),
        "jerk_mean": float(jerk.mean()), "dtw_velocity_mean": float(dtwv.mean()),
        "latency_ms": latency, "device": device_name(), "n_queries": q, "points": int(pred.shape[1]),
        "noise_sweep": sweep,
    }
    if start_radii:
        result["start_perturbation"] = start_perturbation(policy, params, demos, start_radii, start_angles)
    if convergence_tol is not None:
        result["convergence"] = convergence(policy, params, demos, convergence_tol)
    if push_radii:
        from esl_mjx.learn.push import push_metrics  # push builds on this module's rollouts

        result["push"] = push_metrics(policy, params, demos, push_radii, n_angles=push_angles)
    return result, np.asarray(pred)
