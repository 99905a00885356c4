"""esl_mjx.run.compile_log counts one program per new shape, none for a call jit has cached."""

import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.run import compile_log


def _built(t):
    return t["compiles"] + t["cache_hits"]


def test_counts_a_program_per_new_shape_and_none_for_a_cached_call():
    compile_log.start()
    compile_log.start()  # a second start registers nothing twice
    f = jax.jit(lambda x: jnp.cos(x) * 2.75 - 0.5)
    a, b, c = (jax.device_put(np.full(shape, v, np.float32)) for shape, v in (((23,), 1), ((23,), 0), ((5, 23), 1)))
    t0 = compile_log.totals()  # the inputs are made before: a jnp constructor compiles programs of its own
    f(a).block_until_ready()
    t1 = compile_log.totals()
    f(b).block_until_ready()  # same shape: jit's own cache, no program
    t2 = compile_log.totals()
    f(c).block_until_ready()
    t3 = compile_log.totals()
    assert (_built(t1) - _built(t0), _built(t2) - _built(t1), _built(t3) - _built(t2)) == (1, 0, 1)
    assert t1["trace_s"] > t0["trace_s"] and t1["compile_s"] + t1["cache_hits"] > t0["compile_s"] + t0["cache_hits"]
