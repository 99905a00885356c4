"""One compiled set of drawings per policy: the clean drawing, its pushes and its long drawing, scored
as :func:`esl_mjx.learn.push.push_metrics` and :func:`esl_mjx.learn.evaluation.convergence` score them.

``Scorer(policy)`` compiles once; every call with parameters of the same structure reuses it (the
library functions compile afresh per call, which the many readouts of a fold cannot afford). The
numbers are theirs: ``tests/test_recovery_study.py`` checks them against both on one policy.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.data import metrics
from esl_mjx.learn.evaluation import convergence_stats
from esl_mjx.learn.protocol import start_offsets
from esl_mjx.learn.push import end_ratio, pushed_rollout, tail_ratio
from esl_mjx.learn.rollout import n_queries, rollout

from studies.recovery.recipes import AFTER, N_ANGLES, R_EVAL

__all__ = ["Scorer"]


class Scorer:
    """Drawings of ``policy`` from a demo's start: unpushed, pushed by ``R_EVAL`` in ``N_ANGLES``
    directions after each query of ``AFTER``, and continued to twice the demo's length."""

    def __init__(self, policy, demo_len: int = 1000, radius: float = R_EVAL, after=AFTER, n_angles: int = N_ANGLES):
        self.queries = n_queries(demo_len, policy.stride)
        self.long_queries = n_queries(2 * demo_len, policy.stride)
        self.radius, self.after, self.n, self.stride = float(radius), tuple(after), int(n_angles), policy.stride
        offsets = np.asarray(start_offsets((self.radius,), self.n))
        self.qs = jnp.asarray([0] + [q for q in self.after for _ in range(self.n)])
        self.offsets = jnp.asarray(np.concatenate([np.zeros((1, 2), np.float32), *[offsets] * len(self.after)]))
        self._unit = offsets
        queries, long_queries = self.queries, self.long_queries

        def draws(params, start):  # (1 + len(after) * n, 1 + queries * stride, 2); row 0 unpushed
            return jax.vmap(lambda q, o: pushed_rollout(policy, params, start, queries, q, o))(self.qs, self.offsets)

        self._draws = jax.jit(draws)
        self._long = jax.jit(lambda params, start: rollout(policy, params, start, long_queries))
        self._frechet = jax.jit(jax.vmap(metrics.frechet, in_axes=(0, None)))

    def inner(self, params, demo) -> dict[str, float]:
        """The inner-fold numbers of the rule J: the clean Fréchet and the ρ_tail values of each push time."""
        x = self._draws(params, jnp.asarray(demo[0]))
        base = x[0]
        out = {"frechet": float(self._frechet(base[None], jnp.asarray(demo))[0])}
        for i, q in enumerate(self.after):
            out[f"rho_tail_q{q}"] = np.asarray(tail_ratio(x[1 + i * self.n: 1 + (i + 1) * self.n], base, self.radius)).tolist()
        return out

    def heldout(self, params, demo, tol: float = 1.0) -> dict[str, Any]:
        """Everything the held-out table reports for a drawing of ``demo`` (T, 2) from its start; beside
        ρ, ``first_step`` = |x_{n₀+1} − (x_{n₀} + δ)| (n₀ = q·stride), how far the first point drawn after a
        push lands from the pushed pen (a drawing that steers back moves by about one step; one that
        jumps back, by about the push), and ``max_step`` and ``median_step`` of the unpushed drawing."""
        demo = np.asarray(demo, np.float32)
        x = self._draws(params, jnp.asarray(demo[0]))
        fr = np.asarray(self._frechet(x, jnp.asarray(demo)))
        base = x[0]
        xs = np.asarray(x)
        out: dict[str, Any] = {"frechet": float(fr[0]), "radius": self.radius, "n_angles": self.n,
                               "max_step": float(np.linalg.norm(np.diff(xs[0], axis=0), axis=-1).max()),
                               "median_step": float(np.median(np.linalg.norm(np.diff(xs[0], axis=0), axis=-1)))}
        for i, q in enumerate(self.after):
            sl = slice(1 + i * self.n, 1 + (i + 1) * self.n)
            n0 = q * self.stride  # the last point drawn before the push: the pen is fed x[n0] + δ
            first = np.linalg.norm(xs[sl, n0 + 1] - (xs[sl, n0] + self._unit), axis=-1)
            out[f"q{q}"] = {"rho_tail": np.asarray(tail_ratio(x[sl], base, self.radius)).tolist(),
                            "rho_end": np.asarray(end_ratio(x[sl], base, self.radius)).tolist(),
                            "pushed_frechet": fr[sl].tolist(), "first_step": first.tolist()}
        long = np.asarray(self._long(params, jnp.asarray(demo[0])[None]))
        out["convergence"] = convergence_stats(long, demo[-1:], tol)
        return out
