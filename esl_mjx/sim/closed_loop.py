"""The closed loop through the simulator: the policy is fed the arm's *simulated* pen position.

At each policy query the policy sees the pen tip of the simulated Panda (its actual
state, joint noise included), predicts a chunk of 48 waypoints, and the first
``policy.stride`` of them are executed through the writer's IK + MJX position servos,
one waypoint per 10 ms control step. The pen trace is the output::

    pen_0 = reset(start).pen
    for q in range(queries):                       # outer lax.scan (policy queries)
        carry, chunk = policy_step(params, carry, pen)     # (48, 2)
        for k in range(stride):                    # inner lax.scan (control steps)
            state = writer.step(wparams, state, chunk[k]); trace.append(state.pen)

One arm is one call of :func:`closed_loop` (pure; no batch axis); :func:`make_closed_loop`
``vmap``-s it over a flat batch (demos × noise samples) and ``jit``-s at the outermost
call. ``remat=True`` wraps each policy query in ``jax.checkpoint``, so a reverse pass
stores one (writer state, policy carry) per query instead of every physics step's
residuals (see :mod:`esl_mjx.sim.training`).

Works for every model of the :class:`~esl_mjx.models.policy.Policy` interface: the carry is
opaque (ESL/ESN reservoir state, FF nothing, FF + Ens its chunk history).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import jax
import jax.numpy as jnp

from esl_mjx.errors import InvalidConfigError
from esl_mjx.models.policy import Params, Policy
from esl_mjx.sim.writer import Writer, WriterParams

__all__ = ["SimTrace", "sim_queries", "burn_in", "closed_loop", "make_closed_loop", "python_closed_loop"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SimTrace:
    """One drawing on the arm (prefix a batch axis with ``vmap``)."""

    pen: jax.Array  # (1 + Q * stride, 2) LASA units: reset pen, then one per control step
    waypoints: jax.Array  # (Q * stride, 2) the waypoints the policy commanded
    finite: jax.Array  # () bool: every pen point and joint position finite
    unreachable: jax.Array  # () bool: the writer's sticky unreachable flag
    invalid_waypoint: jax.Array  # () bool: the writer's sticky invalid-waypoint flag

    @property
    def valid(self) -> jax.Array:
        """() bool: the arm stayed finite, reachable and received finite waypoints."""
        return self.finite & ~self.unreachable & ~self.invalid_waypoint

    @property
    def drawn(self) -> jax.Array:
        """() bool: a finite pen trace from finite waypoints, which can be scored and trained on.

        Unlike :attr:`valid` it keeps arms whose policy steered off the board or out of the IK's
        reach: their traces are real (the arm went where it could) and are the drawings a policy
        must learn to keep on the board, so dropping them would reward a policy for losing arms.
        """
        return self.finite & ~self.invalid_waypoint


def sim_queries(points: int, stride: int) -> int:
    """Policy queries for a trace of at least ``points`` pen points (start included)."""
    if points < 2 or stride < 1:
        raise InvalidConfigError(f"need points >= 2 and stride >= 1, got points={points!r}, stride={stride!r}")
    return math.ceil((points - 1) / stride)


def burn_in(policy: Policy, params: Params, inputs: jax.Array, n: jax.Array):
    """The policy's carry after its first ``n`` queries, fed ``inputs[:n]`` (Q, 2) (the demo, no arm).

    ``n`` may be traced (0 <= n <= Q; queries past it leave the carry alone), so segments of a
    drawing that start at different queries share one compiled program. Used to start a training
    segment mid-drawing with the reservoir in the state the demo's beginning leads to.
    """
    def body(c, x):
        carry, i = c
        new, _ = policy.policy_step(params, carry, x)
        carry = jax.tree.map(lambda a, b: jnp.where(i < n, a, b), new, carry)
        return (carry, i + 1), None

    (carry, _), _ = jax.lax.scan(body, (policy.init_carry(params, ()), jnp.zeros((), jnp.int32)), inputs)
    return carry


def closed_loop(policy: Policy, writer: Writer, params: Params, wparams: WriterParams, rng: jax.Array,
                start: jax.Array, queries: int, remat: bool = True, carry=None) -> SimTrace:
    """Draws one trajectory on the arm from LASA point ``start`` (2,); see the module docstring.

    Args:
      policy, writer: the static halves (functions, ids, config).
      params: the policy's ``{"trainable", "fixed", "norm"}`` pytree.
      wparams: the writer's :class:`WriterParams` (MJX model, IK constants, joint noise).
      rng: PRNG key of this arm (joint noise).
      start: (2,) LASA start point (the demo's first point).
      queries: number of policy queries (static); the trace has ``1 + queries * stride`` points.
      remat: ``jax.checkpoint`` each policy query (bounded reverse-mode memory).
      carry: the policy's carry to start from (default its initial one; see :func:`burn_in`).
    """
    state = writer.reset(wparams, rng, start)
    stride = policy.stride

    def control(s, wp):  # one waypoint (2,) -> one control step
        s = writer.step(wparams, s, wp)
        ok = jnp.all(jnp.isfinite(s.pen)) & jnp.all(jnp.isfinite(s.data.qpos))
        return s, (s.pen, ok)

    def query(c, _):
        s, carry = c
        carry, chunk = policy.policy_step(params, carry, s.pen)  # (48, 2)
        wps = chunk[:stride]  # (stride, 2)
        s, (pens, ok) = jax.lax.scan(control, s, wps)  # (stride, 2), (stride,)
        return (s, carry), (pens, wps, jnp.all(ok))

    body = jax.checkpoint(query) if remat else query
    carry = policy.init_carry(params, ()) if carry is None else carry
    (final, _), (pens, wps, ok) = jax.lax.scan(body, (state, carry), None, length=queries)
    pen = jnp.concatenate([state.pen[None], pens.reshape(queries * stride, 2)])  # (1 + Q stride, 2)
    finite = jnp.all(ok) & jnp.all(jnp.isfinite(state.pen))
    return SimTrace(pen=pen, waypoints=wps.reshape(queries * stride, 2), finite=finite,
                    unreachable=final.metrics["unreachable"], invalid_waypoint=final.metrics["invalid_waypoint"])


def make_closed_loop(policy: Policy, writer: Writer, queries: int, remat: bool = False) -> Callable:
    """``jit(vmap(closed_loop))`` over a flat batch: ``(params, wparams, rngs (B,), starts (B, 2)) -> SimTrace``.

    ``params`` and ``wparams`` are shared by the batch (arguments, never captured constants).
    """

    def one(params, wparams, rng, start):
        return closed_loop(policy, writer, params, wparams, rng, start, queries, remat)

    return jax.jit(jax.vmap(one, in_axes=(None, None, 0, 0)))


def python_closed_loop(policy: Policy, writer: Writer, params: Params, wparams: WriterParams, rng: jax.Array,
                       start: jax.Array, queries: int) -> jax.Array:
    """Reference: the same drawing as a Python loop over jitted ``writer.step`` / ``policy_step``.

    Returns the pen trace (1 + queries * stride, 2) as a NumPy-backed array. Slow; for tests.
    """
    step = jax.jit(writer.step)
    pstep = jax.jit(policy.policy_step)
    state = jax.jit(writer.reset)(wparams, rng, start)
    carry = policy.init_carry(params, ())
    pens = [state.pen]
    for _ in range(queries):
        carry, chunk = pstep(params, carry, state.pen)
        for k in range(policy.stride):
            state = step(wparams, state, chunk[k])
            pens.append(state.pen)
    return jnp.stack(pens)
