"""What a process spent compiling, as JAX reports it: programs XLA built, and persistent-cache hits.

JAX emits a duration event for every backend compile (``/jax/core/compile/backend_compile_duration``)
and one for tracing and lowering each program; a persistent compilation cache hit replaces the backend
compile (``/jax/compilation_cache/cache_hits``). :func:`totals` sums them since :func:`start`, so a
long program (the arm study) can say in its progress lines how much of its time was compilation:

    compile_s = sum of backend compile durations,   trace_s = sum of tracing + lowering durations

>>> import jax, numpy as np
>>> start()
>>> x = jax.device_put(np.ones(11, np.float32))
>>> before = totals()
>>> _ = jax.jit(lambda x: x * 3.25 + 1.5)(x).block_until_ready()
>>> totals()["compiles"] + totals()["cache_hits"] - before["compiles"] - before["cache_hits"]
1
"""

from __future__ import annotations

import threading

import jax

__all__ = ["start", "totals"]

_BACKEND = "/jax/core/compile/backend_compile_duration"
_TRACE = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/jaxpr_to_mlir_module_duration")
_HIT = "/jax/compilation_cache/cache_hits"

_lock = threading.Lock()
_sums = {"compiles": 0, "compile_s": 0.0, "trace_s": 0.0, "cache_hits": 0}
_started = False


def _on_duration(event: str, duration: float, **_) -> None:
    with _lock:
        if event == _BACKEND:
            _sums["compiles"] += 1
            _sums["compile_s"] += float(duration)
        elif event in _TRACE:
            _sums["trace_s"] += float(duration)


def _on_event(event: str, **_) -> None:
    if event == _HIT:
        with _lock:
            _sums["cache_hits"] += 1


def start() -> None:
    """Registers the listeners (once per process; later calls do nothing)."""
    global _started
    with _lock:
        if _started:
            return
        _started = True
    jax.monitoring.register_event_duration_secs_listener(_on_duration)
    jax.monitoring.register_event_listener(_on_event)


def totals() -> dict:
    """``{compiles, compile_s, trace_s, cache_hits}`` since :func:`start`."""
    with _lock:
        return dict(_sums)
