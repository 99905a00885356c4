"""Several seeds in one compiled program: their states, parameters and arms stacked on a leading axis.

Seeds of one architecture differ only in their arrays, so one end-to-end train step serves them all:
:func:`stack` puts each seed's tree (train state, fixed parameters, normaliser, batch) on a new axis 0
and :class:`SeedPrograms` ``jit(vmap(...))`` of :func:`esl_mjx.sim.training.train_step` over it, the
writer's parameters shared. One compile, one launch per step for every seed, and the arms of all
seeds in each kernel: the step is latency-bound (docs/benchmarks.md), so S seeds cost about what one
does.

A seed's reservoir is a Bernoulli sample, padded to its longest row, so two seeds' ELL matrices
(``indices``/``values``, ``t_indices``/``t_values``: (N, k)) can differ in ``k``. :func:`stack` pads
every seed to the widest with index 0 and value 0, entries that add nothing to the product:

    (W x)_i = sum_j values[i, j] x[indices[i, j]] = sum_{j < k_s} values[i, j] x[indices[i, j]] + 0

Any other leaf whose shape differs between seeds is refused (:class:`~esl_mjx.errors.InvalidConfigError`).

The batch of a step is (S, B, ...): seeds x arms. :func:`shard_seeds` splits its arm axis over the
devices (``NamedSharding(mesh, P(None, "batch"))``) and replicates the rest, so each device runs
every seed's share of the arms and XLA's partitioner all-reduces each seed's gradient mean.

>>> import jax.numpy as jnp
>>> t = stack([{"values": jnp.ones((3, 2)), "b": jnp.zeros(4)}, {"values": jnp.ones((3, 1)), "b": jnp.ones(4)}])
>>> t["values"].shape, t["values"][1].tolist(), t["b"].shape
((2, 3, 2), [[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]], (2, 4))
>>> unstack(t, 1)["b"].tolist()
[1.0, 1.0, 1.0, 1.0]
"""

from __future__ import annotations

import functools
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from esl_mjx.errors import InvalidConfigError
from esl_mjx.models.reservoir import set_matvec_backend
from esl_mjx.sim.data_parallel import AXIS, check_batch
from esl_mjx.sim.training import SimSetup, batch_loss, train_step

__all__ = ["ELL_LEAVES", "gather_traced", "stack", "unstack", "shard_seeds", "replicate_seeds", "SeedPrograms"]

ELL_LEAVES = ("indices", "values", "t_indices", "t_values")  # padded along their last axis (fan-in)


def _name(path) -> str:
    """The leaf's own name: its last dictionary key (an nnx Variable's ``.value`` attribute skipped)."""
    for k in reversed(path):
        if isinstance(k, jax.tree_util.DictKey):
            return str(k.key)
    return ""


def stack(trees: Sequence[Any]) -> Any:
    """The seeds' trees (same structure) on a new leading axis; ELL leaves padded to the widest."""
    if not trees:
        raise InvalidConfigError("stack needs at least one seed's tree")
    flat = [jax.tree_util.tree_flatten_with_path(t) for t in trees]
    treedef = flat[0][1]
    for i, (_, td) in enumerate(flat[1:], 1):
        if td != treedef:
            raise InvalidConfigError(f"seed {i}'s tree differs in structure from seed 0's")
    out = []
    for j, (path, _) in enumerate(flat[0][0]):
        leaves = [jnp.asarray(f[0][j][1]) for f in flat]
        shapes = {x.shape for x in leaves}
        if len(shapes) > 1:
            name = _name(path)
            if name not in ELL_LEAVES or {x.shape[:-1] for x in leaves} != {leaves[0].shape[:-1]}:
                raise InvalidConfigError(f"leaf {jax.tree_util.keystr(path)} has shapes {sorted(shapes)} across "
                                         f"seeds; only the ELL widths ({', '.join(ELL_LEAVES)}) may differ")
            k = max(x.shape[-1] for x in leaves)
            leaves = [jnp.pad(x, [(0, 0)] * (x.ndim - 1) + [(0, k - x.shape[-1])]) for x in leaves]
        out.append(jnp.stack(leaves))
    return jax.tree_util.tree_unflatten(treedef, out)


def unstack(tree: Any, i: int) -> Any:
    """Seed ``i``'s slice of a stacked tree (ELL leaves keep the common width: same product)."""
    return jax.tree.map(lambda x: x[i], tree)


def shard_seeds(batch: Any, mesh: Mesh) -> Any:
    """A stacked batch (S, B, ...) on the mesh, its arm axis B split over the devices."""
    leaves = jax.tree.leaves(batch)
    arms = {int(np.shape(x)[1]) for x in leaves if np.ndim(x) >= 2}
    if len(arms) != 1:
        raise InvalidConfigError(f"every stacked batch leaf needs the same arm axis 1, got sizes {sorted(arms)}")
    check_batch(arms.pop(), mesh, "arms per seed")
    return jax.device_put(batch, NamedSharding(mesh, PartitionSpec(None, AXIS)))


def replicate_seeds(tree: Any, mesh: Mesh) -> Any:
    """Stacked states and parameters on every device (each device holds every seed's)."""
    return jax.device_put(tree, NamedSharding(mesh, PartitionSpec()))


def gather_traced(f):
    """``f`` traced with the JAX gather as the reservoir's matvec: the one backend that batches over a stack
    of matrices like any JAX op (the native and host kernels broadcast one matrix against the states' batch
    axes; the Pallas kernel is not tested over a batch of matrices)."""

    @functools.wraps(f)
    def traced(*args, **kwargs):
        old = set_matvec_backend("gather")
        try:
            return f(*args, **kwargs)
        finally:
            set_matvec_backend(old)

    return traced


@gather_traced
def _seeds_step(state, params, wparams, batch, setup: SimSetup):
    return jax.vmap(functools.partial(train_step, setup=setup), in_axes=(0, 0, None, 0))(state, params, wparams, batch)


@gather_traced
def _seeds_loss(trainable, params, wparams, batch, setup: SimSetup):
    return jax.vmap(functools.partial(batch_loss, setup=setup), in_axes=(0, 0, None, 0))(trainable, params, wparams,
                                                                                         batch)


class SeedPrograms:
    """``train_step`` and ``batch_loss`` of :mod:`esl_mjx.sim.training` over stacked seeds, jitted once.

    ``train_step(state, params, wparams, batch, setup=)``: stacked :class:`~esl_mjx.learn.training.TrainState`
    (donated), stacked ``{"fixed", "norm"}``, the writer's shared parameters, a stacked
    :class:`~esl_mjx.sim.training.SimBatch` -> ``(state, metrics)``, each metric (S,).
    ``batch_loss(trainable, params, wparams, batch, setup=)`` -> ``(loss (S,), metrics)``.
    """

    def __init__(self):
        self.train_step = jax.jit(_seeds_step, static_argnames="setup", donate_argnums=0)
        self.batch_loss = jax.jit(_seeds_loss, static_argnames="setup")
