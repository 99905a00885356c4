"""Recovery after a push: does a closed-loop drawing come back to its shape once the pen is moved?

A push displaces the pen by ``δ = r (cos φ, sin φ)`` once, after query ``q`` of a closed-loop
drawing (:mod:`esl_mjx.learn.rollout`): the position fed into query ``q + 1`` is ``p + δ``, and the
policy draws on from there. With ``x`` the unpushed drawing and ``x^δ`` the pushed one (same
length, point ``j`` at the same time in both), over the last quarter ``J`` of the drawing:

    ρ_tail = (1 / |J|) Σ_{j ∈ J} |x^δ_j − x_j| / r,        ρ_end = |x^δ_last − x_last| / r.

A drawing that returns to its unpushed path has ρ → 0; one that ignores its input and keeps
every later point displaced (an open-loop template, :func:`template_policy`) has ρ = 1 exactly;
ρ > 1 means the push grows. Pushes are made after the queries at about a quarter and a half of
the drawing (:func:`push_queries`), in ``n_angles`` directions per radius; the summary is the
median over demos and directions of ρ_tail and ρ_end, and the pushed drawing's Fréchet distance
to the demo.

>>> push_queries(21)
(5, 10)
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.data import metrics
from esl_mjx.data.windows import CHUNK
from esl_mjx.errors import InvalidConfigError
from esl_mjx.learn.protocol import start_offsets
from esl_mjx.learn.rollout import n_queries, rollout
from esl_mjx.models.policy import Params, Policy

__all__ = ["RADII", "push_queries", "pushed_rollout", "push_drawer", "tail_ratio", "end_ratio", "template_policy", "push_metrics",
           "check_push"]

RADII: tuple[float, ...] = (2.0, 5.0, 10.0)  # dataset units (LASA values span about ±50)


def push_queries(queries: int) -> tuple[int, int]:
    """The queries after which pushes are made: about a quarter and a half of ``queries``."""
    return max(1, round(queries / 4)), max(1, round(queries / 2))


def check_push(radii, after, queries: int) -> None:
    """Refuses a radius that is not a positive number and a push after the last query (or before the first)."""
    for r in radii:
        if not (isinstance(r, (int, float, np.floating)) and np.isfinite(r) and r > 0):
            raise InvalidConfigError(f"push radius {r!r}: must be a positive number")
    for q in after:
        if not (isinstance(q, (int, np.integer)) and 1 <= q < queries):
            raise InvalidConfigError(f"push after query {q!r}: must be an integer in [1, {queries}) "
                                     f"(the drawing has {queries} queries)")


def pushed_rollout(policy: Policy, params: Params, start: jax.Array, queries: int, after: int,
                   offset: jax.Array) -> jax.Array:
    """The closed-loop drawing of :func:`esl_mjx.learn.rollout.rollout` (no feedback noise) with the
    pen moved by ``offset`` (..., 2) after query ``after``: (..., 1 + queries * stride, 2).

    ``offset`` zero gives the unpushed drawing, bit for bit the same computation.
    """
    offset = jnp.broadcast_to(jnp.asarray(offset, start.dtype), start.shape)
    at = (jnp.arange(queries) == after).reshape((queries,) + (1,) * start.ndim)
    return rollout(policy, params, start, queries, offsets=jnp.where(at, offset, 0.0))


@functools.lru_cache(maxsize=None)
def push_drawer(policy: Policy, queries: int):
    """``jit(pushed_rollout)`` of ``policy`` and ``queries`` (arguments ``params, start, after, offset``),
    one per pair: every push time, direction and parameter set of one structure reuses its compile."""
    return jax.jit(lambda p, s, q, o: pushed_rollout(policy, p, s, queries, q, o))


def tail_ratio(pushed, unpushed, r: float):
    """ρ_tail of the module docstring for drawings (..., T, 2): the mean over the last ``T // 4`` points.

    >>> x = np.zeros((8, 2)); y = x + np.array([3.0, 4.0])
    >>> float(tail_ratio(y, x, 5.0))
    1.0
    """
    n = pushed.shape[-2] // 4
    return jnp.linalg.norm(pushed[..., -n:, :] - unpushed[..., -n:, :], axis=-1).mean(-1) / r


def end_ratio(pushed, unpushed, r: float):
    """ρ_end of the module docstring: ``|pushed_last − unpushed_last| / r``."""
    return jnp.linalg.norm(pushed[..., -1, :] - unpushed[..., -1, :], axis=-1) / r


def template_policy(curve: np.ndarray, stride: int = CHUNK) -> tuple[Policy, Params]:
    """A policy that replays ``curve`` (T, 2) open loop, as displacements from wherever the pen is:

        chunk_k(i) = p + c(k s + i) − c(k s),   i = 1..s,

    ``p`` the fed position at query ``k``, ``s = stride``, ``c`` the curve held at its last point past its
    end. Drawn from ``curve[0]`` without a push it reproduces ``curve``; a push moves every later
    point by the push, so ρ_tail = ρ_end = 1. The no-model templates (``inner_prior``, the shifted
    mean demo) become policies this way and run through the same evaluation code as the models.

    >>> import numpy as np
    >>> pol, par = template_policy(np.arange(10.0)[:, None].repeat(2, 1), stride=4)
    >>> from esl_mjx.learn.rollout import rollout
    >>> rollout(pol, par, jnp.zeros(2), 3)[:, 0].tolist()
    [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 9.0, 9.0, 9.0]
    """
    curve = jnp.asarray(curve, jnp.float32)
    if curve.ndim != 2 or curve.shape[-1] != 2 or curve.shape[0] < 2:
        raise InvalidConfigError(f"template curve must be (T >= 2, 2), got {tuple(curve.shape)}")

    def init_carry(params, batch_shape):
        return jnp.zeros(tuple(batch_shape), jnp.int32)

    def policy_step(params, k, position):
        c = params["curve"]
        idx = jnp.minimum(k[..., None] * stride + jnp.arange(stride + 1), c.shape[0] - 1)  # (..., s + 1)
        pts = c[idx]  # (..., s + 1, 2)
        return k + 1, position[..., None, :] + pts[..., 1:, :] - pts[..., :1, :]

    return Policy("template", init_carry, policy_step, stride), {"curve": curve}


def push_metrics(policy: Policy, params: Params, demos: np.ndarray, radii=RADII, after=None,
                 n_angles: int = 8) -> dict[str, Any]:
    """Pushes of every radius, after every query of ``after`` (default :func:`push_queries`), in
    ``n_angles`` directions, on drawings from each demo's start (demos (..., T, 2): (D, T, 2) for one
    shape, (S, D, T, 2) for a multi-task policy whose task inputs broadcast against starts (S, D, 2)):

    ``{"radii", "after", "n_angles", "by": {"r<r>_q<q>": {"rho_tail_median", "rho_end_median",
    "pushed_frechet_median", "pushed_frechet_mean"}}}`` (medians over demos × directions).
    """
    demos = jnp.asarray(demos, jnp.float32)
    queries = n_queries(demos.shape[-2], policy.stride)
    after = push_queries(queries) if after is None else tuple(int(q) for q in after)
    radii = tuple(float(r) for r in radii)
    check_push(radii, after, queries)
    starts = demos[..., 0, :]
    draw = push_drawer(policy, queries)
    vm = jax.vmap(metrics.frechet)
    frechet_b = jax.jit(lambda x, d: vm(x.reshape(-1, *x.shape[-2:]), d.reshape(-1, *d.shape[-2:])))
    base = draw(params, starts, 0, jnp.zeros_like(starts))
    by = {}
    for q in after:
        for r in radii:
            tails, ends, fr = [], [], []
            for o in start_offsets((r,), n_angles):
                x = draw(params, starts, q, jnp.broadcast_to(jnp.asarray(o), starts.shape))
                tails.append(tail_ratio(x, base, r))
                ends.append(end_ratio(x, base, r))
                fr.append(frechet_b(x, demos))
            by[f"r{r:g}_q{q}"] = {"rho_tail_median": float(jnp.median(jnp.stack(tails))),
                                  "rho_end_median": float(jnp.median(jnp.stack(ends))),
                                  "pushed_frechet_median": float(jnp.median(jnp.stack(fr))),
                                  "pushed_frechet_mean": float(jnp.mean(jnp.stack(fr)))}
    return {"radii": list(radii), "after": list(after), "n_angles": int(n_angles), "queries": queries, "by": by}
