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
import subprocess
import sys
import time

from esl_mjx.run.cli import parser, run_cli

__all__ = ["main"]


def _one(impl: str, demos: int, repeats: int, drawings: int) -> dict:
    """One measurement in this process: ``impl`` is ``ours``, ``numpy`` or ``jax``."""
    from bench.esn_timings import demo_windows, ours, reservoirpy_esn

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
    from bench.esn_timings import UNITS
    from esl_mjx.learn.evaluation import device_name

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
