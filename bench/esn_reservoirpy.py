"""ESN on all 210 LASA demos: ours vs ReservoirPy 0.4 (NumPy and JAX backends), same run.

``python -m bench.esn_reservoirpy [--quick] [--backends numpy,jax]``

Same hyperparameters on both sides: 5000 units, recurrent connectivity 0.01 with weights
U[-0.5, 0.5] scaled to spectral radius 0.2, dense W_in ~ U[-1, 1] × input scale 0.1, leak 0.25,
tanh, ridge 1e-6 with a bias; inputs are the paper's windows (first point of each 49-point
window, normalised), targets the next 48 points. ReservoirPy needs its own environment
(``pip install reservoirpy==0.4.2``: not a project dependency); without it only ours runs.

* **fit**: from nothing to a fitted readout — reservoir construction (incl. the spectral
  radius), teacher-forced states of all demos, ridge solve.
* **drawing**: one closed-loop drawing (21 queries, each fed the last point of the previous
  chunk), batch 1; ours compiled (median of repeats), ReservoirPy a Python loop of ``step``.
  Ours also draws all demos in one vmapped call.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import time

import esl_mjx  # noqa: F401  (XLA CPU flag)
import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.data import lasa
from esl_mjx.learn.evaluation import device_name
from esl_mjx.data.windows import fit_normaliser, make_windows, normalise

__all__ = ["demo_windows", "ours", "reservoirpy_esn", "main"]

UNITS, P, SR, LEAK, INPUT_SCALE, RIDGE, QUERIES = 5000, 0.01, 0.2, 0.25, 0.1, 1e-6, 21


def demo_windows(n_shapes: int):
    pos = np.concatenate([s.pos for s in lasa.load_all(lasa.SHAPES[:n_shapes])]).astype(np.float32)
    norm = fit_normaliser(pos)
    w = make_windows(normalise(jnp.asarray(pos), norm))
    return norm, w.inputs, w.targets  # (D, 20, 2), (D, 20, 48, 2)


def ours(norm, inputs, targets, repeats: int) -> dict:
    import dataclasses

    from esl_mjx.learn.pipeline import fit_esn_readout
    from esl_mjx.learn.policies import init_policy
    from esl_mjx.learn.rollout import make_rollout
    from esl_mjx.learn.config import RunConfig

    cfg = RunConfig(model="esn", n_nodes=UNITS, connectivity=P, spectral_radius=SR, leak=LEAK,
                    input_scale=INPUT_SCALE, ridge=RIDGE, input_noise=0.0, topology="bernoulli")
    cfg = dataclasses.replace(cfg, washout=0)
    t0 = time.perf_counter()
    policy, params, graphdef = init_policy(cfg, norm)
    params = {**params, "trainable": fit_esn_readout(cfg, graphdef, params, inputs, targets)}
    jax.block_until_ready(params["trainable"])
    fit_s = time.perf_counter() - t0
    draw = make_rollout(policy, QUERIES, noisy=False)
    start = jnp.asarray(inputs[0, 0]) * norm.scale + norm.centre  # dataset units
    draw(params, start).block_until_ready()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        draw(params, start).block_until_ready()
        times.append(time.perf_counter() - t0)
    starts = jnp.asarray(inputs[:, 0]) * norm.scale + norm.centre
    draw(params, starts).block_until_ready()
    t0 = time.perf_counter()
    out = draw(params, starts).block_until_ready()
    batch_s = time.perf_counter() - t0
    return {"fit_s": fit_s, "draw_ms": 1e3 * statistics.median(times), "batch_ms_per_drawing": 1e3 * batch_s / len(starts),
            "first_chunk": np.asarray(out[0, 1:49])}


def reservoirpy_esn(backend: str, inputs, targets, drawings: int) -> dict:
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
    return {"fit_s": fit_s, "draw_ms": 1e3 * statistics.median(times)}


def main(argv=None) -> int:
    from esl_mjx.run.cli import run_cli

    return run_cli(_main, argv)


def _main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m bench.esn_reservoirpy", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="3 shapes (21 demos) instead of 30 (210)")
    p.add_argument("--backends", default="numpy,jax")
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--drawings", type=int, default=3, help="ReservoirPy closed-loop drawings timed")
    args = p.parse_args(argv)
    norm, inputs, targets = demo_windows(3 if args.quick else 30)
    rows = [("esl_mjx (jit)", ours(norm, inputs, targets, args.repeats))]
    if importlib.util.find_spec("reservoirpy") is None:
        print("reservoirpy not installed: only ours measured (pip install reservoirpy==0.4.2)")
    else:
        for b in [b for b in args.backends.split(",") if b]:
            rows.append((f"reservoirpy 0.4 ({b})", reservoirpy_esn(b, inputs, targets, args.drawings)))
    print(f"device: {device_name()}; {inputs.shape[0]} demos x {inputs.shape[1]} windows; {UNITS} units")
    print(f"{'implementation':<26}{'fit s':>9}{'drawing ms':>12}{'fit ratio':>11}{'draw ratio':>12}")
    base = rows[0][1]
    for name, r in rows:
        print(f"{name:<26}{r['fit_s']:>9.2f}{r['draw_ms']:>12.2f}{r['fit_s'] / base['fit_s']:>10.1f}x"
              f"{r['draw_ms'] / base['draw_ms']:>11.1f}x")
    print(f"ours, all {inputs.shape[0]} drawings in one vmapped call: {base['batch_ms_per_drawing']:.3f} ms per drawing")


if __name__ == "__main__":
    raise SystemExit(main())
