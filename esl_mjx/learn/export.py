"""A trained policy's closed-loop query step as a ``jax.export`` artifact (``python -m eval.export``).

The artifact is one function of static shapes, the parameters, the normaliser and the fixed
reservoir baked in as constants::

    points, state = step(position, state)   # position (B, 2) -> points (B, stride, 2), LASA units

``points`` are the ``stride`` points the policy executes before its next query: the whole chunk
of 48 for ESL, ESN and FF, the first ``ens_period`` points of the ensembled chunk for FF + Ens
(the rest of that chunk is recomputed at the next query). ``state`` is the policy's carry
flattened to a tuple of arrays: ``((B, N),)`` for ESL / ESN (the reservoir state, the authors'
``(1, 5000)`` dynamics state), ``((B, 0),)`` for FF, and the ensembling history after it for
FF + Ens. The first state is zeros of the artifact's input shapes (``exported.in_avals[1:]``),
checked here. Drawing is then the loop of :func:`esl_mjx.learn.rollout.rollout`: feed the last
executed point back as the next position (``examples/redraw_exported.py`` does it with jax and
numpy alone).

The reservoir product is traced with the pure-JAX gather (:func:`~esl_mjx.models.reservoir.
set_matvec_backend`): the native CPU kernel is an XLA custom call and the host kernel a Python
callback, neither of which serialises. The artifact is lowered for every platform of
``platforms`` (default CPU and CUDA), so the file made on a CPU also runs on a GPU.
"""

from __future__ import annotations

import os
import pathlib
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from esl_mjx.errors import CheckpointMissingError, InvalidConfigError
from esl_mjx.learn.run_dir import load_policy, policy_dir, read_policy_config
from esl_mjx.models.policy import Params, Policy
from esl_mjx.models.reservoir import set_matvec_backend
from esl_mjx.run.atomic_write import write_bytes
from esl_mjx.run.cli import writable_dir
from esl_mjx.run.run_dir import BEST_CHECKPOINT, CHECKPOINTS, has_checkpoint

__all__ = ["PLATFORMS", "query_step", "export_policy", "export_run"]

PLATFORMS = ("cpu", "cuda")  # lowered for both: one artifact for the CPU and the GPU


def query_step(policy: Policy, params: Params, batch: int) -> tuple[Callable, tuple[jax.Array, ...]]:
    """``(step, state0)``: the pure step of the module docstring over flat states, and its first state."""
    carry0 = policy.init_carry(params, (batch,))
    leaves0, treedef = jax.tree.flatten(carry0)
    if not all(np.all(np.asarray(x) == 0) for x in leaves0):  # the artifact's users start from zeros
        raise InvalidConfigError(f"policy {policy.name!r}: its first carry is not all zeros; cannot export it")

    def step(position: jax.Array, state: tuple[jax.Array, ...]) -> tuple[jax.Array, tuple[jax.Array, ...]]:
        # The barrier keeps XLA from folding the baked-in parameters into the arithmetic (e.g. a
        # transposed readout or a reciprocal scale): the artifact then rounds as the run's own
        # drawing, whose parameters are arguments, did.
        baked = jax.lax.optimization_barrier(params)
        carry, chunk = policy.policy_step(baked, jax.tree.unflatten(treedef, list(state)), position)
        return chunk[:, : policy.stride, :], tuple(jax.tree.leaves(carry))

    return step, tuple(leaves0)


def export_policy(policy: Policy, params: Params, batch: int = 1,
                  platforms: tuple[str, ...] = PLATFORMS) -> jax.export.Exported:
    """The :class:`jax.export.Exported` query step of ``policy`` at batch ``batch`` (pure-JAX gather)."""
    if not isinstance(batch, int) or batch < 1:
        raise InvalidConfigError(f"export batch must be an integer >= 1, got {batch!r}")
    step, state0 = query_step(policy, params, batch)
    position = jax.ShapeDtypeStruct((batch, 2), jnp.float32)
    state = tuple(jax.ShapeDtypeStruct(x.shape, x.dtype) for x in state0)
    old = set_matvec_backend("gather")  # traced now, inside export: a custom call would not serialise
    try:
        return jax.export.export(jax.jit(step), platforms=tuple(platforms))(position, state)
    finally:
        set_matvec_backend(old)


def _policy_has_checkpoint(run_dir: pathlib.Path) -> bool:
    """Whether the policy of ``run_dir`` has a finished checkpoint, without creating any folder."""
    wd = policy_dir(run_dir)
    return has_checkpoint(wd / BEST_CHECKPOINT) or has_checkpoint(wd / CHECKPOINTS)


def export_run(run_dir: str | os.PathLike, out: str | os.PathLike, batch: int = 1,
               platforms: tuple[str, ...] = PLATFORMS) -> jax.export.Exported:
    """Exports the policy of a run directory (LASA or sim) to ``out``, written atomically.

    A run without a config or checkpoint is a :class:`CheckpointMissingError` naming it, raised
    before anything is computed or written.
    """
    run_dir, out = pathlib.Path(run_dir), pathlib.Path(out)
    read_policy_config(run_dir)  # no / damaged config.json: a typed error naming it
    if not _policy_has_checkpoint(run_dir):
        raise CheckpointMissingError(f"no checkpoint under {str(run_dir)!r}: train it first")
    if out.is_dir():
        raise InvalidConfigError(f"--out {str(out)!r} is a folder, not a file name")
    writable_dir(str(out.parent), "--out's folder")
    policy, params, _ = load_policy(run_dir)
    exported = export_policy(policy, params, batch, platforms)
    write_bytes(out, bytes(exported.serialize()))
    return exported
