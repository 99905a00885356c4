"""Timings of the simulated writer: its control step against bare MJX, and one end-to-end gradient step.

* :func:`writer_throughput`: env-steps/s vs batch of ``substeps`` x ``mjx.step`` with a fixed control
  (``bare``) and of ``Writer.step`` (``full``: board target, ``ik_iterations`` DLS steps, joint noise,
  the same physics, the pen-tip kinematics), each a jitted ``lax.scan`` of ``steps`` control steps,
  timed after a warm-up call, best of ``repeats``; one env-step is one control step (one LASA point).
* :func:`grad_step`: ``jit(train_step)`` of :mod:`esl_mjx.sim.training` (compile timed apart), seconds
  per step after a warm-up call, and the device's peak memory (``None`` on a CPU, which reports none).
* :func:`writer_agreement`: what a cheaper writer setting (fewer IK iterations or substeps) costs in
  accuracy: the pen traces of two writers replaying the same waypoints, compared point by point.
* :func:`control_steps` and :func:`arm_batch`: K control steps of a batch of arms as one ``lax.scan``,
  forward and under ``jax.value_and_grad``, and arms reset on the LASA S demos to run them from.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Iterator
from typing import Any

import jax
import jax.numpy as jnp

from esl_mjx.learn.config import RunConfig

__all__ = ["best_time", "writer_throughput", "grad_step", "writer_agreement", "control_steps", "arm_batch"]


def best_time(fn, *args, repeats: int) -> float:
    """Best wall time of ``fn(*args)`` over ``repeats`` calls, after one compiling / warm-up call."""
    jax.block_until_ready(fn(*args))
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return best


def writer_throughput(env, batches: list[int], steps: int, repeats: int, noise: float) -> Iterator[dict[str, Any]]:
    """``{"batch", "bare", "full"}`` (env-steps/s) per batch size, as each is measured."""
    from mujoco import mjx

    params = env.params(qpos_noise=noise)
    sub = env.config.substeps
    t = jnp.arange(steps, dtype=jnp.float32)
    wps = 10.0 * jnp.stack([jnp.cos(t / 5), jnp.sin(t / 5)], -1)  # (steps, 2) a small circle

    @jax.jit
    def bare(m, d):  # d: (B,) batch of mjx.Data
        def ctrl_step(d, _):
            d, _ = jax.lax.scan(lambda d, _: (jax.vmap(mjx.step, (None, 0))(m, d), None), d, None, length=sub)
            return d, None

        return jax.lax.scan(ctrl_step, d, None, length=steps)[0].qpos

    @jax.jit
    def full(p, s):  # s: (B,) batch of WriterState
        step = jax.vmap(env.step, (None, 0, None))
        return jax.lax.scan(lambda s, wp: (step(p, s, wp), None), s, wps)[0].pen

    reset = jax.jit(jax.vmap(env.reset, (None, 0, None)))
    for b in batches:
        s = reset(params, jax.random.split(jax.random.key(0), b), jnp.zeros(2))
        tb = best_time(bare, params.model, s.data, repeats=repeats)
        tf = best_time(full, params, s, repeats=repeats)
        yield dict(batch=b, bare=b * steps / tb, full=b * steps / tf)


def grad_step(cfg: RunConfig, batch: int, points: int, steps: int, remat: bool, writer, *, segments: bool = False,
              compile_only: bool = False, compiler_options: dict | None = None) -> dict[str, Any]:
    """Seconds per end-to-end gradient step of a fresh ``cfg`` policy (after compile), compile seconds,
    arm-steps/s and peak memory, at ``batch`` arms of ``points`` points, sharded over every device.

    ``lower_s`` (tracing, Python) is the part of ``compile_s`` before XLA. ``segments``: each arm draws a
    random ``points``-long segment after a burn-in (``train.sim --segments``). ``compile_only``: stop after
    the compile (it fills a persistent compilation cache, if one is set), ``step_s`` NaN.
    ``compiler_options``: XLA options of this compile (e.g. a lower backend optimisation level for a
    CPU smoke run, whose compile otherwise takes minutes).
    """
    from esl_mjx.data import lasa
    from esl_mjx.data.windows import fit_normaliser
    from esl_mjx.learn.training import init_train_state, make_optimizer
    from esl_mjx.learn.policies import init_policy
    from esl_mjx.sim.closed_loop import sim_queries
    from esl_mjx.sim.data_parallel import make_mesh, peak_memory_gb, replicate, shard_batch
    from esl_mjx.sim.training import NOISE_STREAM, SimSetup, make_batch, train_step

    data = lasa.load(cfg.shape)
    policy, params, _ = init_policy(cfg, fit_normaliser(data.pos))
    tx = make_optimizer(cfg)
    setup = SimSetup(policy, writer, tx, sim_queries(points, policy.stride), remat)
    mesh = make_mesh()
    state = replicate(init_train_state(cfg, params["trainable"], tx, NOISE_STREAM), mesh)
    shared = replicate({"fixed": params["fixed"], "norm": params["norm"]}, mesh)
    wparams = replicate(writer.params(qpos_noise=0.01), mesh)
    stride = policy.stride if segments else None
    batch_ = shard_batch(make_batch(data.pos, batch, points, jax.random.key(0), stride), mesh)
    fn = jax.jit(train_step, static_argnames="setup")
    t0 = time.perf_counter()
    lowered = fn.lower(state, shared, wparams, batch_, setup=setup)
    lower_s = time.perf_counter() - t0
    compiled = lowered.compile(compiler_options)
    compile_s = time.perf_counter() - t0
    arm_steps = batch * setup.queries * policy.stride
    info = dict(remat=remat, batch=batch, points=points, segments=segments, lower_s=lower_s, compile_s=compile_s,
                device=jax.devices()[0].device_kind, n_devices=len(jax.devices()))
    if compile_only:
        nan = float("nan")
        return dict(info, step_s=nan, arm_steps_per_s=nan, peak_gb=peak_memory_gb(), loss=nan)
    times = []
    for _ in range(steps + 1):  # first call: warm-up (allocation), not timed
        t = time.perf_counter()
        state, m = compiled(state, shared, wparams, batch_)
        jax.block_until_ready(m["loss"])
        times.append(time.perf_counter() - t)
    per = sum(times[1:]) / max(len(times) - 1, 1)
    return dict(info, step_s=per, arm_steps_per_s=arm_steps / per, peak_gb=peak_memory_gb(), loss=float(m["loss"]))


def writer_agreement(base, other, waypoints, noise: float = 0.0) -> dict[str, float]:
    """Pen-trace difference (LASA units) of writer ``other`` from ``base`` replaying ``waypoints`` (B, T, 2).

    Both replay with the same noise keys; returns the max and mean point distance and the max
    IK residual (m) of ``other``. Two settings of one writer that compute the same numbers (e.g.
    ``unroll``) agree to float rounding; a physics or IK change shows up here before any training.
    """
    import numpy as np

    keys = jax.random.split(jax.random.key(0), waypoints.shape[0])
    wps = jnp.asarray(waypoints, jnp.float32)
    ta = base.replay(base.params(qpos_noise=noise), keys, wps)
    tb = other.replay(other.params(qpos_noise=noise), keys, wps)
    d = np.linalg.norm(np.asarray(ta.pen, np.float64) - np.asarray(tb.pen, np.float64), axis=-1)  # (B, T)
    return dict(max_pen_diff=float(d.max()), mean_pen_diff=float(d.mean()),
                max_ik_error=float(np.asarray(tb.ik_error).max()))


def control_steps(writer, remat: bool = False):
    """``(forward, grad)``: K control steps of a batch of arms as one ``lax.scan`` (not jitted).

    ``forward(params, state, waypoints (K, B, 2)) -> (final state, pens (K, B, 2))``;
    ``grad(params, state, waypoints) -> (loss, (d loss / d waypoints, d loss / d state.data.qpos))`` with
    ``loss`` the pens' mean squared distance to their waypoints. ``remat``: each control step under
    ``jax.checkpoint`` (its internals recomputed in the backward pass instead of stored).
    """
    step = jax.vmap(writer.step, (None, 0, 0))

    def body(params, state, waypoint):
        state = step(params, state, waypoint)
        return state, state.pen

    body = jax.checkpoint(body) if remat else body

    def forward(params, state, waypoints):
        return jax.lax.scan(lambda s, wp: body(params, s, wp), state, waypoints)

    def loss(waypoints, qpos, params, state):
        _, pens = forward(params, state.replace(data=state.data.replace(qpos=qpos)), waypoints)
        return jnp.mean(jnp.sum((pens - waypoints) ** 2, axis=-1))

    def grad(params, state, waypoints):
        return jax.value_and_grad(loss, argnums=(0, 1))(waypoints, state.data.qpos, params, state)

    return forward, grad


RESET_CHUNK = 64  # arms per reset call: one compiled reset serves every batch size (the arms are independent)


def arm_batch(writer, params, batch: int, scan: int):
    """``(state, waypoints (K, B, 2))``: ``batch`` arms reset on points of the LASA S demos and the next
    ``scan`` points of each arm's demo. Arm i draws demo ``i mod 7`` from point ``97 (i div 7) mod (1000 - K)``."""
    import numpy as np

    from esl_mjx.data import lasa

    demos = lasa.load("S").pos  # (7, 1000, 2)
    arm = np.arange(batch)
    demo, start = arm % len(demos), (arm // len(demos) * 97) % (demos.shape[1] - scan)
    points = demos[demo[:, None], start[:, None] + np.arange(scan + 1)].astype(np.float32)  # (B, K + 1, 2)
    n = -(-batch // RESET_CHUNK) * RESET_CHUNK  # padded with the first arms again
    idx = np.arange(n) % batch
    keys, starts = jax.random.split(jax.random.key(0), batch)[idx], jnp.asarray(points[idx, 0])
    chunks = [_reset(writer)(params, keys[i:i + RESET_CHUNK], starts[i:i + RESET_CHUNK]) for i in range(0, n, RESET_CHUNK)]
    state = jax.tree.map(lambda *c: jnp.concatenate(c)[:batch], *chunks)
    return state, jnp.asarray(points[:, 1:].transpose(1, 0, 2))


@functools.cache
def _reset(writer):
    return jax.jit(jax.vmap(writer.reset, (None, 0, 0)))
