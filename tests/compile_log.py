"""Counts XLA compilations inside a block (in the style of optax's ``log_compilations`` tests).

    with compile_log() as compiles:
        fn(new_args)
    assert compiles == []          # the second call hit the jit cache
"""

from __future__ import annotations

import contextlib
import logging

import jax

__all__ = ["compile_log"]


@contextlib.contextmanager
def compile_log():
    """Yields a list that receives the message of every compilation started inside the block."""
    records: list[str] = []
    handler = logging.Handler()
    handler.emit = lambda r: records.append(r.getMessage()) if "Compiling" in r.getMessage() else None
    logger = logging.getLogger("jax")
    logger.addHandler(handler)
    try:
        with jax.log_compiles():
            yield records
    finally:
        logger.removeHandler(handler)
