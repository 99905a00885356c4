"""Many arms writing at once: one trained policy per shape on batched MJX, ready to tile into one video.

Each arm is the closed loop of :mod:`esl_mjx.sim.closed_loop` (the policy fed the simulated pen,
its waypoints through the writer's IK + MJX servos). That trace keeps the pen, not the joints a
renderer needs, so each arm's waypoints are replayed through the same ``writer.step`` from the same
reset and PRNG key (each step splits the key exactly as in the loop): the replay *is* the drawing,
joint for joint, and its pen equals the loop's (tested; any writer with ``reset``/``step`` serves).

Arms whose parameter pytrees have the same structure and shapes (one architecture, one reservoir
width) share one ``jit(vmap(...))`` program over stacked parameters; others get their own. A
shorter drawing (a smaller stride) is padded with its last pose, so every arm has T rows.
"""

from __future__ import annotations

import os
from typing import Any, NamedTuple

import numpy as np

from esl_mjx.errors import InvalidConfigError

__all__ = ["GridArm", "load_grid", "grid_rollouts"]


class GridArm(NamedTuple):
    """One tile of the grid: a shape and the policy that writes it."""

    shape: str  # LASA name (``"LShape"``)
    run: str  # run directory
    policy: Any  # esl_mjx.models.policy.Policy
    params: Any  # its parameter pytree


def load_grid(runs, shapes=None) -> list[GridArm]:
    """The arms of run directories ``runs`` (one policy each), on ``shapes`` (default: each run's own).

    Raises before any compute: no run, a shape count that differs from the run count, an unknown
    shape (named), a missing or damaged run, a run trained on another shape than its listed one.
    """
    from esl_mjx.data import lasa
    from esl_mjx.learn.run_dir import load_policy
    from tasks import resolve_task

    runs = [str(r) for r in runs]
    if not runs:
        raise InvalidConfigError("--grid needs at least one run directory")
    if shapes is not None:
        shapes = [resolve_task("panda_write", s) for s in shapes]  # an unknown shape: UnknownTaskError naming it
        if len(shapes) != len(runs):
            raise InvalidConfigError(f"--shapes names {len(shapes)} shapes for {len(runs)} --grid runs")
    for run in runs:
        if not os.path.isdir(run):
            raise InvalidConfigError(f"--grid run directory {run!r} does not exist")
    arms = []
    for i, run in enumerate(runs):
        policy, params, cfg = load_policy(run)  # typed errors for a damaged or untrained run
        trained = lasa.resolve_name(cfg.shape)
        if shapes is not None and shapes[i] != trained:
            raise InvalidConfigError(f"--grid run {run!r} was trained on {trained!r}, not {shapes[i]!r}")
        arms.append(GridArm(trained, run, policy, params))
    return arms


def _signature(params) -> tuple:
    """What decides whether two parameter pytrees stack: structure, shapes, dtypes."""
    import jax

    leaves, tree = jax.tree.flatten(params)
    return tree, tuple((np.shape(x), np.asarray(x).dtype.str) for x in leaves)


def _program(policy, writer, queries: int):
    """``jit(vmap(draw))`` over (stacked params, keys, starts) -> pen (B, T, 2), qpos (B, T, nq),
    replayed pen (B, T, 2)."""
    import jax
    import jax.numpy as jnp

    from esl_mjx.sim.closed_loop import closed_loop

    def draw(params, wparams, rng, start):
        def replay(s, wp):  # one control step of the loop again, keeping what the renderer needs
            s = writer.step(wparams, s, wp)
            return s, (s.data.qpos, s.pen)

        trace = closed_loop(policy, writer, params, wparams, rng, start, queries, remat=False)
        state = writer.reset(wparams, rng, start)
        _, (qpos, pen) = jax.lax.scan(replay, state, trace.waypoints)  # (Q stride, nq), (Q stride, 2)
        return (trace.pen, jnp.concatenate([state.data.qpos[None], qpos]),
                jnp.concatenate([state.pen[None], pen]))  # reset row first, as the loop's pen

    return jax.jit(jax.vmap(draw, in_axes=(0, None, 0, 0)))


def grid_rollouts(arms: list[GridArm], *, noise: float = 0.0, seed: int = 0, demo: int = 0,
                  points: int = 1000, writer=None) -> dict[str, np.ndarray]:  # fmt: skip
    """Every arm draws its shape from demo ``demo``'s start under joint noise ``noise`` (rad), arm ``i``
    with key ``split(key(seed), n)[i]``, for at least ``points`` points.

    Returns ``qpos`` (n, T, 7), ``pen`` (n, T, 2) the closed loop's pen trace (LASA units),
    ``replay_pen`` (n, T, 2) the pen of the replayed joints (equal to ``pen``), ``steps`` (n,) the
    unpadded length of each arm's drawing.
    """
    import jax
    import jax.numpy as jnp

    from esl_mjx.data import lasa
    from esl_mjx.sim.closed_loop import sim_queries
    from esl_mjx.sim.writer import get_writer

    if not 0 <= demo <= 6:
        raise InvalidConfigError(f"--demo {demo} must be in 0..6")
    if not (np.isfinite(noise) and noise >= 0):
        raise InvalidConfigError(f"--noise {noise} must be finite and >= 0")
    if points < 2:
        raise InvalidConfigError(f"--points {points} must be >= 2")
    writer = writer or get_writer()
    wparams = writer.params(qpos_noise=float(noise))
    keys = jax.random.split(jax.random.key(seed), len(arms))
    starts = np.stack([np.asarray(lasa.load(a.shape).pos[demo, 0], np.float32) for a in arms])  # (n, 2)
    groups: dict[tuple, list[int]] = {}
    for i, a in enumerate(arms):
        groups.setdefault((a.policy.name, a.policy.stride, _signature(a.params)), []).append(i)
    out: list[Any] = [None] * len(arms)
    for idx in groups.values():
        policy = arms[idx[0]].policy  # same architecture and shapes: one program serves the group
        fn = _program(policy, writer, sim_queries(points, policy.stride))
        stacked = jax.tree.map(lambda *x: jnp.stack(x), *(arms[i].params for i in idx))
        res = [np.asarray(r) for r in fn(stacked, wparams, keys[np.asarray(idx)], jnp.asarray(starts[idx]))]
        for j, i in enumerate(idx):
            out[i] = tuple(r[j] for r in res)
    steps = np.array([len(o[0]) for o in out])
    pen, qpos, replay_pen = (np.stack([_hold(o[k], steps.max()) for o in out]) for k in range(3))
    return {"qpos": qpos, "pen": pen, "replay_pen": replay_pen, "steps": steps}


def _hold(x: np.ndarray, rows: int) -> np.ndarray:
    """``x`` (t, d) padded to ``rows`` rows with its last row (a finished arm holds still)."""
    return np.concatenate([x, np.repeat(x[-1:], rows - len(x), axis=0)])
