"""How long a call takes, as every benchmark here times it: one untimed warm-up call, then the wall
time of each timed call; a jitted program's tracing, compile and run timed apart.

A timed call must return only when its work is done: a JAX call is wrapped in ``jax.block_until_ready``
(JAX dispatches asynchronously). The warm-up call takes the compile, the allocations and the cold caches.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

__all__ = ["wall_times", "compiled_timing", "quick_compile_options"]


def wall_times(call: Callable[[], object], repeats: int) -> list[float]:
    """Seconds of each of ``repeats`` calls of ``call()``, after one untimed warm-up call."""
    call()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        call()
        times.append(time.perf_counter() - t)
    return times


def compiled_timing(fn, args: tuple, repeats: int, compiler_options: dict | None = None,
                    scopes: tuple[str, ...] = ()) -> dict:
    """Lower, compile and time ``jax.jit(fn)(*args)``: seconds of each, the median wall time of
    ``repeats`` calls after a warm-up call, the compiled program's :func:`bench.hlo.hlo_size`, and what
    one call runs (:func:`bench.hlo.hlo_executed`; ``hlo_by_scope``: kernels per ``"pass/scope"`` of ``scopes``)."""
    import jax

    from bench.hlo import hlo_executed, hlo_size

    t0 = time.perf_counter()
    lowered = jax.jit(fn).lower(*args)
    t1 = time.perf_counter()
    compiled = lowered.compile(compiler_options)
    t2 = time.perf_counter()
    text = compiled.as_text()
    size, run = hlo_size(text), hlo_executed(text, scopes)
    times = wall_times(lambda: jax.block_until_ready(compiled(*args)), repeats)
    return dict(lower_s=t1 - t0, compile_s=t2 - t1, time_s=statistics.median(times), times_s=times,
                hlo_instructions=size["instructions"], hlo_fusions=size["fusions"], hlo_kernels_run=run["kernels"],
                hlo_loop_iterations=run["iterations"], hlo_unknown_trips=run["unknown_trips"],
                hlo_by_scope={"/".join(k): v for k, v in run["by_scope"].items()})


def quick_compile_options(quick: bool) -> dict | None:
    """XLA options of a ``--quick`` run: on a CPU the backend at -O0 (the same numbers; minutes less
    compile, slower steps: a smoke run, not a measurement); None otherwise."""
    import jax

    return {"xla_backend_optimization_level": 0} if quick and jax.default_backend() == "cpu" else None
