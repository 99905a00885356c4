"""Data parallelism over every visible device: a 1-D ``Mesh`` and the batch axis sharded on it.

The sim training batch (arms: demos × noise samples) is split along its leading axis
over a mesh axis ``"batch"`` with ``NamedSharding(mesh, P("batch"))``; parameters, the
MJX model and the reservoir are replicated (``P()``). Under ``jax.jit`` XLA's SPMD
partitioner runs each device's arms locally and turns the batch mean of the loss and
of the gradient into an all-reduce: no ``pmap``, no hand-written ``pmean``.

Multi-host: :func:`maybe_initialize_distributed` calls ``jax.distributed.initialize``
only when asked, i.e. when ``JAX_COORDINATOR_ADDRESS`` (with ``JAX_NUM_PROCESSES`` and
``JAX_PROCESS_ID``) is set, or ``ESL_MJX_DISTRIBUTED=auto`` (Slurm / Open MPI / TPU
auto-detection). Each process then passes its own slice of the global batch to
:func:`shard_batch`, which assembles the global array with
``jax.make_array_from_process_local_data``.

>>> mesh = make_mesh()
>>> check_batch(4 * mesh.size, mesh)
>>> check_batch(4 * mesh.size + 1, mesh) if mesh.size > 1 else None
"""

from __future__ import annotations

import os
from typing import Any, Mapping

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from esl_mjx.errors import BatchShardingError, InvalidConfigError

__all__ = ["AXIS", "maybe_initialize_distributed", "make_mesh", "check_batch", "shard_batch", "replicate",
           "peak_memory_gb"]

AXIS = "batch"


def maybe_initialize_distributed(env: Mapping[str, str] | None = None) -> bool:
    """Joins a multi-process JAX job if the environment asks for one; returns whether it did.

    Must run before any JAX computation. ``JAX_COORDINATOR_ADDRESS=host:port`` with
    ``JAX_NUM_PROCESSES`` and ``JAX_PROCESS_ID`` gives explicit arguments;
    ``ESL_MJX_DISTRIBUTED=auto`` lets JAX detect the cluster. Otherwise nothing happens.
    """
    env = os.environ if env is None else env
    if env.get("JAX_COORDINATOR_ADDRESS"):
        try:
            n, pid = int(env["JAX_NUM_PROCESSES"]), int(env["JAX_PROCESS_ID"])
        except (KeyError, ValueError):
            raise InvalidConfigError(
                "JAX_COORDINATOR_ADDRESS is set: JAX_NUM_PROCESSES and JAX_PROCESS_ID must be integers, got "
                f"{env.get('JAX_NUM_PROCESSES')!r}, {env.get('JAX_PROCESS_ID')!r}") from None
        jax.distributed.initialize(coordinator_address=env["JAX_COORDINATOR_ADDRESS"], num_processes=n,
                                   process_id=pid)
        return True
    if env.get("ESL_MJX_DISTRIBUTED") == "auto":
        jax.distributed.initialize()
        return True
    return False


def make_mesh(devices: list | None = None) -> Mesh:
    """A 1-D mesh with axis ``"batch"`` over ``devices`` (default: all global devices)."""
    devices = jax.devices() if devices is None else list(devices)
    if not devices:
        raise InvalidConfigError("make_mesh needs at least one device")
    return Mesh(np.asarray(devices), (AXIS,))


def check_batch(batch: int, mesh: Mesh, name: str = "batch") -> None:
    """Raises :class:`BatchShardingError` unless ``batch`` splits evenly over the mesh (before compute);
    ``name`` is what the message calls it (``select batch``: the fixed validation batch, also sharded)."""
    n = mesh.size
    if not isinstance(batch, (int, np.integer)) or batch < 1 or batch % n:
        flag = "--" + name.replace(" ", "-")
        raise BatchShardingError(
            f"{name} {batch!r} is not a positive multiple of the {n} devices of the mesh "
            f"({', '.join(sorted({d.platform for d in mesh.devices.flat}))}); use e.g. {flag} {max(n, (int(batch) // n) * n or n)}")


def shard_batch(tree: Any, mesh: Mesh) -> Any:
    """Puts every leaf (B, ...) of ``tree`` on the mesh, split along axis 0.

    Single process: ``tree`` is the global batch. Multi-process: each process passes its
    local rows (B / process_count, ...), which become one global array.
    """
    leaves = jax.tree.leaves(tree)
    if not leaves:
        return tree
    local = {int(np.shape(x)[0]) if np.ndim(x) else -1 for x in leaves}
    if len(local) != 1 or -1 in local:
        raise BatchShardingError(f"every batch leaf needs the same leading axis, got sizes {sorted(local)}")
    check_batch(local.pop() * jax.process_count(), mesh)
    sharding = NamedSharding(mesh, PartitionSpec(AXIS))
    if jax.process_count() == 1:
        return jax.device_put(tree, sharding)
    return jax.tree.map(lambda x: jax.make_array_from_process_local_data(sharding, np.asarray(x)), tree)


def replicate(tree: Any, mesh: Mesh) -> Any:
    """Puts every leaf of ``tree`` on every device of the mesh (parameters, MJX model)."""
    return jax.device_put(tree, NamedSharding(mesh, PartitionSpec()))


def peak_memory_gb() -> float | None:
    """The first device's peak allocation so far (GB), where the backend reports one (GPUs do, the CPU not)."""
    stats = jax.devices()[0].memory_stats() or {}
    return stats["peak_bytes_in_use"] / 1e9 if "peak_bytes_in_use" in stats else None
