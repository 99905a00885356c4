"""The ESN of ``bench.esn_reservoirpy``, fit and drawn by each implementation and timed: ours, and
ReservoirPy 0.4 with its NumPy or its JAX backend, on the same hyperparameters and windows (the module
docstring of ``bench.esn_reservoirpy`` says which, and what each time covers)."""

from __future__ import annotations

import statistics
import time

import esl_mjx  # noqa: F401  (XLA CPU flag)
import jax
import jax.numpy as jnp
import numpy as np

from bench.timing import wall_times
from esl_mjx.data import lasa
from esl_mjx.data.windows import fit_normaliser, make_windows, normalise

__all__ = ["UNITS", "QUERIES", "demo_windows", "ours", "reservoirpy_esn", "reservoirpy_jax_batched"]

UNITS, P, SR, LEAK, INPUT_SCALE, RIDGE, QUERIES = 5000, 0.01, 0.2, 0.25, 0.1, 1e-6, 21


def demo_windows(n_demos: int):
    """The paper's windows of the first ``n_demos`` // 7 shapes (7 demos each)."""
    pos = np.concatenate([s.pos for s in lasa.load_all(lasa.SHAPES[:n_demos // 7])]).astype(np.float32)
    norm = fit_normaliser(pos)
    w = make_windows(normalise(jnp.asarray(pos), norm))
    return norm, w.inputs, w.targets  # (D, 20, 2), (D, 20, 48, 2)


def ours(norm, inputs, targets, repeats: int) -> dict:
    """esl_mjx's ESN: fit seconds, ms of a batch-1 drawing (median of ``repeats``), ms per drawing of all
    demos' drawings in one call, and ``first_chunk``: points 1 to 48 of the first demo's drawing."""
    import dataclasses

    from esl_mjx.learn.pipeline import fit_esn_readout
    from esl_mjx.learn.policies import init_policy
    from esl_mjx.learn.rollout import make_rollout
    from esl_mjx.learn.config import DataConfig, ReadoutConfig, ReservoirConfig, RunConfig

    cfg = RunConfig(model="esn", reservoir=ReservoirConfig(n_nodes=UNITS, connectivity=P, spectral_radius=SR, leak=LEAK,
                                                           input_scale=INPUT_SCALE, topology="bernoulli"),
                    readout=ReadoutConfig(ridge=RIDGE), data=DataConfig(input_noise=0.0))
    cfg = dataclasses.replace(cfg, readout=dataclasses.replace(cfg.readout, washout=0))
    t0 = time.perf_counter()
    policy, params, graphdef = init_policy(cfg, norm)
    params = {**params, "trainable": fit_esn_readout(cfg, graphdef, params, inputs, targets)}
    jax.block_until_ready(params["trainable"])
    fit_s = time.perf_counter() - t0
    draw = make_rollout(policy, QUERIES, noisy=False)
    start = jnp.asarray(inputs[0, 0]) * norm.scale + norm.centre  # dataset units
    times = wall_times(lambda: draw(params, start).block_until_ready(), repeats)
    starts = jnp.asarray(inputs[:, 0]) * norm.scale + norm.centre
    draw(params, starts).block_until_ready()
    t0 = time.perf_counter()
    out = draw(params, starts).block_until_ready()
    batch_s = time.perf_counter() - t0
    return {"fit_s": fit_s, "draw_ms": 1e3 * statistics.median(times), "batch_ms_per_drawing": 1e3 * batch_s / len(starts),
            "first_chunk": np.asarray(out[0, 1:49])}


def reservoirpy_esn(backend: str, inputs, targets, drawings: int) -> dict:
    """ReservoirPy's ESN (``backend``: ``numpy`` or ``jax``): fit seconds, ms of a batch-1 drawing (median of
    ``drawings``, a Python loop of ``step``) and ms per drawing of all demos' drawings."""
    if backend == "jax":
        from reservoirpy.jax import mat_gen
        from reservoirpy.jax.nodes import Reservoir, Ridge
    else:
        from reservoirpy import mat_gen
        from reservoirpy.nodes import Reservoir, Ridge

    x = np.asarray(inputs, np.float64)  # (demos, windows, 2)
    y = np.asarray(targets, np.float64).reshape(*targets.shape[:2], -1)  # (demos, windows, 96)
    if backend == "numpy":  # a list of series (an array OOMs at 210 demos); JAX's Ridge needs the array
        x, y = list(x), list(y)
    t0 = time.perf_counter()
    res = Reservoir(units=UNITS, lr=LEAK, sr=SR, input_scaling=INPUT_SCALE, input_connectivity=1.0,
                    rc_connectivity=P, W=mat_gen.uniform(low=-0.5, high=0.5),
                    Win=mat_gen.uniform(low=-1.0, high=1.0), seed=0)
    model = res >> Ridge(ridge=RIDGE)
    model.fit(x, y)
    fit_s = time.perf_counter() - t0
    times = []
    for d in range(drawings):
        res.reset()
        u = x[d][0]
        t0 = time.perf_counter()
        for _ in range(QUERIES):
            u = np.asarray(model.step(u)).reshape(48, 2)[-1]
        times.append(time.perf_counter() - t0)
    out = {"fit_s": fit_s, "draw_ms": 1e3 * statistics.median(times)}
    if backend == "jax":
        out["batch_ms_per_drawing"] = reservoirpy_jax_batched(model, res, x[:, 0])
    else:  # no batch API: the drawings one after another
        out["batch_ms_per_drawing"] = out["draw_ms"]
    return out


def reservoirpy_jax_batched(model, res, starts) -> float:
    """ms per drawing of all ``starts`` (D, 2) at once: vmap of a closed-loop scan of ReservoirPy's jitted step."""
    res.reset()
    readout = model.outputs[0]
    init = {node: node.state for node in model.nodes}
    buffers = model.feedback_buffers

    def draw(u0):
        def query(carry, _):
            states, u = carry
            _, new = model._step((buffers, states), {res: u})  # its own step: W @ s (BCOO) + Win u, Ridge
            y = new[readout]["out"]
            return (new, y.reshape(48, 2)[-1]), y
        return jax.lax.scan(query, (init, u0), None, length=QUERIES)[1]

    f = jax.jit(jax.vmap(draw))
    u = jnp.asarray(starts, jnp.float32)
    return 1e3 * wall_times(lambda: f(u).block_until_ready(), 1)[0] / len(starts)
