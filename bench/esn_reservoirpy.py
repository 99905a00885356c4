"""ESN on the LASA demos: ours vs ReservoirPy 0.4 (NumPy and JAX backends), side by side, same run.

``python -m bench.esn_reservoirpy [--quick] [--demos 21 210] [--backends numpy,jax] [--mem-gb 8]``

Same hyperparameters on both sides: 5000 units, recurrent connectivity 0.01 with weights
U[-0.5, 0.5] scaled to spectral radius 0.2, dense W_in ~ U[-1, 1] × input scale 0.1, leak 0.25,
tanh, ridge 1e-6 with a bias; inputs are the paper's windows (first point of each 49-point
window, normalised), targets the next 48 points. ReservoirPy needs its own environment
(``pip install reservoirpy==0.4.2``: not a project dependency); without it only ours runs.

* **fit**: from nothing to a fitted readout — reservoir construction (incl. the spectral
  radius), teacher-forced states of all demos, ridge solve.
* **drawing**: one closed-loop drawing (21 queries, each fed the last point of the previous
  chunk), batch 1; ours compiled (median of repeats), ReservoirPy a Python loop of ``step``.
* **batched drawing**: all demos' drawings, time per drawing. Ours: one vmapped compiled call.
  ReservoirPy JAX: ``jax.vmap`` of a ``lax.scan`` over its own jitted ``Model._step`` (its state
  dict and weights as they are after ``fit``). ReservoirPy NumPy has no batch API: its
  per-drawing loop, i.e. the batch-1 figure.

Each implementation and demo count runs in its own process (ReservoirPy's JAX backend changes
global JAX state; a failure must not take the others with it) under an address-space cap of
``--mem-gb`` (this machine is shared: ReservoirPy JAX's ridge fit asks for one (5000, 5000) Gram
matrix per demo, 21 GB at 210 demos, and must fail fast instead of swapping). A failed run is a
table row with its error line.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import resource
import statistics
import subprocess
import sys
import time

import esl_mjx  # noqa: F401  (XLA CPU flag)
import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.data import lasa
from esl_mjx.learn.evaluation import device_name
from esl_mjx.data.windows import fit_normaliser, make_windows, normalise
from esl_mjx.run.cli import parser, run_cli

__all__ = ["demo_windows", "ours", "reservoirpy_esn", "reservoirpy_jax_batched", "main"]

UNITS, P, SR, LEAK, INPUT_SCALE, RIDGE, QUERIES = 5000, 0.01, 0.2, 0.25, 0.1, 1e-6, 21


def demo_windows(n_demos: int):
    """The paper's windows of the first ``n_demos`` // 7 shapes (7 demos each)."""
    pos = np.concatenate([s.pos for s in lasa.load_all(lasa.SHAPES[:n_demos // 7])]).astype(np.float32)
    norm = fit_normaliser(pos)
    w = make_windows(normalise(jnp.asarray(pos), norm))
    return norm, w.inputs, w.targets  # (D, 20, 2), (D, 20, 48, 2)


def ours(norm, inputs, targets, repeats: int) -> dict:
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
    f(u).block_until_ready()
    t0 = time.perf_counter()
    f(u).block_until_ready()
    return 1e3 * (time.perf_counter() - t0) / len(starts)


def _one(impl: str, demos: int, repeats: int, drawings: int) -> dict:
    """One measurement in this process: ``impl`` is ``ours``, ``numpy`` or ``jax``."""
    norm, inputs, targets = demo_windows(demos)
    if impl == "ours":
        r = ours(norm, inputs, targets, repeats)
        r.pop("first_chunk")
        return r
    return reservoirpy_esn(impl, inputs, targets, drawings)


def _spawn(impl: str, demos: int, args) -> dict:
    """Runs :func:`_one` in a child process capped at ``--mem-gb``; its result, or its error line."""
    cap = int(args.mem_gb * (1 << 30))

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))

    cmd = [sys.executable, "-m", "bench.esn_reservoirpy", "--one", impl, "--demos", str(demos),
           "--repeats", str(args.repeats), "--drawings", str(args.drawings)]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, preexec_fn=limit)
    for line in done.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    err = [ln for ln in (done.stderr or "").splitlines() if ln.strip()]
    why = next((ln for ln in reversed(err) if "Error" in ln or "error" in ln), err[-1] if err else "no output")
    return {"error": f"exit {done.returncode} after {time.perf_counter() - t0:.0f} s: {why.strip()[:300]}"}


def main(argv=None) -> int:
    return run_cli(_main, argv)


def _main(argv=None) -> None:
    p = parser("bench.esn_reservoirpy", __doc__)
    p.add_argument("--quick", action="store_true", help="21 demos (3 shapes) only")
    p.add_argument("--demos", type=int, nargs="+", default=[21, 210], help="multiples of 7, at most 210")
    p.add_argument("--backends", default="numpy,jax")
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--drawings", type=int, default=3, help="ReservoirPy closed-loop drawings timed")
    p.add_argument("--mem-gb", type=float, default=8.0, help="address-space cap of each measurement")
    p.add_argument("--one", default=None, choices=("ours", "numpy", "jax"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    from esl_mjx.errors import InvalidConfigError

    demos = [21] if args.quick else args.demos
    if any(d < 7 or d > 210 or d % 7 for d in demos) or args.repeats < 1 or args.drawings < 1 or args.mem_gb <= 0:
        raise InvalidConfigError(f"--demos multiples of 7 in [7, 210], --repeats/--drawings >= 1, --mem-gb > 0: "
                                 f"got {demos}, {args.repeats}, {args.drawings}, {args.mem_gb}")
    if args.one:  # the child process
        print("RESULT " + json.dumps(_one(args.one, demos[0], args.repeats, args.drawings)), flush=True)
        return
    impls = ["ours"]
    if importlib.util.find_spec("reservoirpy") is None:
        print("reservoirpy not installed: only ours measured (pip install reservoirpy==0.4.2)")
    else:
        impls += [b for b in args.backends.split(",") if b]
    rows = []
    for d in demos:
        for impl in impls:
            rows.append((d, impl, _spawn(impl, d, args)))
            print(d, impl, rows[-1][2], flush=True)
    name = {"ours": "esl_mjx (jit)", "numpy": "ReservoirPy 0.4.2, NumPy", "jax": "ReservoirPy 0.4.2, JAX"}
    print(f"\n{device_name()}; {UNITS} units; each row its own process (cap {args.mem_gb:g} GB)\n\n"
          "| demos | implementation | fit (s) | drawing, batch 1 (ms) | batched drawing (ms per drawing) | "
          "fit ratio | drawing ratio | batched ratio |\n|---|---|---|---|---|---|---|---|")
    for d, impl, r in rows:
        base = next(q for e, i, q in rows if e == d and i == "ours")
        if "error" in r:
            print(f"| {d} | {name[impl]} | failed: {r['error']} | | | | | |")
            continue
        ratio = lambda k: f"{r[k] / base[k]:.1f}x" if "error" not in base else "-"
        print(f"| {d} | {name[impl]} | {r['fit_s']:.2f} | {r['draw_ms']:.2f} | {r['batch_ms_per_drawing']:.3f} | "
              f"{ratio('fit_s')} | {ratio('draw_ms')} | {ratio('batch_ms_per_drawing')} |")


if __name__ == "__main__":
    raise SystemExit(main())
