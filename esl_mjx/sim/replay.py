"""Replaying a LASA demo through IK + the MJX Panda under joint noise: the noise floor of a perfect policy.

For each noise level (joint noise sigma in radians at every control step, on the joint positions,
the actuator targets or both) a batch of arms, each with its own key, writes the demo's own
waypoints open loop (no learned policy); each pen trace is scored against the demo (Fréchet, LASA
units) and the arms flagged unreachable or fed an invalid waypoint are counted.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["NOISE_ON", "replay"]

NOISE_ON = ("qpos", "ctrl", "both")


def replay(shape: str, noise: list[float], batch: int, *, demo: int = 0, seed: int = 0, noise_on: str = "qpos"):
    """``(metrics, arrays)``: per level ``frechet`` per arm with mean/std and the flag counts; arrays
    ``pen`` (levels, batch, T, 2), ``demo`` (T, 2), ``qpos`` (levels, batch, T, 7), ``noise`` (levels,)."""
    import jax
    import jax.numpy as jnp

    from esl_mjx.data import lasa
    from esl_mjx.data.metrics import frechet
    from esl_mjx.sim import writer

    data = lasa.load(shape)
    waypoints = data.pos[demo].astype(np.float32)  # (T, 2)
    env = writer.get_writer(writer.default_config())
    writer.check_waypoints(env.config.mapping, waypoints)
    wps = jnp.asarray(np.broadcast_to(waypoints, (batch,) + waypoints.shape))
    keys = jax.random.split(jax.random.key(seed), batch)
    fr_fn = jax.jit(jax.vmap(frechet, (0, None)))
    pens, qposs, levels = [], [], {}
    t0 = time.perf_counter()
    for sigma in noise:
        qn, cn = (sigma if noise_on in ("qpos", "both") else 0.0), (sigma if noise_on in ("ctrl", "both") else 0.0)
        tr = env.replay(env.params(qpos_noise=qn, ctrl_noise=cn), keys, wps)
        fr = np.asarray(fr_fn(tr.pen, jnp.asarray(waypoints)))
        pens.append(np.asarray(tr.pen))
        qposs.append(np.asarray(tr.qpos))
        levels[f"{sigma:g}"] = dict(
            sigma=sigma, frechet=fr.tolist(), frechet_mean=float(fr.mean()), frechet_std=float(fr.std()),
            unreachable_arms=int(np.asarray(tr.unreachable).any(1).sum()),
            invalid_waypoint_arms=int(np.asarray(tr.invalid_waypoint).any(1).sum()),
        )  # fmt: skip
    c = env.config
    metrics = dict(
        shape=data.name, demo=demo, batch=batch, seed=seed, noise_on=noise_on, steps=len(waypoints),
        ctrl_dt=c.ctrl_dt, substeps=c.substeps, ik_iterations=c.ik_iterations, board_scale_m=c.mapping.scale,
        levels=levels, seconds=time.perf_counter() - t0,
    )  # fmt: skip
    arrays = dict(pen=np.stack(pens), demo=waypoints, qpos=np.stack(qposs), noise=np.asarray(noise))
    return metrics, arrays
