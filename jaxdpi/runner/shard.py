"""Sharding a batch axis over the local devices (``jax.sharding``).

A batched run (``Simulation.run_batch``, the impact batches of the sweeps) is one
``jit(vmap(...))`` program over a leading batch axis B. Putting its inputs on a
:class:`~jax.sharding.Mesh` with one axis ``"batch"`` (``NamedSharding(mesh,
P("batch"))`` for leaves with the batch axis, replicated otherwise) lets XLA split the
members over the devices; the outputs keep the sharding, so the host loop between
chunks needs no change. B must be a multiple of the device count: :func:`padding` says
how many copies of member 0 to append, and the caller drops them from the results.

On one CPU the mesh has one device and nothing changes. Tests force two host devices
with ``XLA_FLAGS=--xla_force_host_platform_device_count=2`` (set before JAX starts).
Across machines the same program runs multi-process after ``jax.distributed.initialize``
(``jax.devices()`` then lists every process's devices; see the README).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

BATCH_AXIS = "batch"


def local_mesh(devices=None) -> Mesh | None:
    """A one-axis mesh over ``devices`` (default: every device JAX sees); None if one."""
    devices = jax.devices() if devices is None else list(devices)
    if len(devices) <= 1:
        return None
    return Mesh(np.asarray(devices), (BATCH_AXIS,))


def device_count(mesh: Mesh | None) -> int:
    return 1 if mesh is None else int(mesh.devices.size)


def padding(batch: int, mesh: Mesh | None) -> int:
    """Members to append so that ``batch`` is a multiple of the mesh's device count."""
    n = device_count(mesh)
    return (-int(batch)) % n


def pad_tree(tree, n_pad: int):
    """Append ``n_pad`` copies of member 0 along every leaf's leading axis."""
    if n_pad == 0:
        return tree

    def pad(a):
        a = jnp.asarray(a)
        return jnp.concatenate([a, jnp.repeat(a[:1], n_pad, axis=0)], axis=0)

    return jax.tree_util.tree_map(pad, tree)


def put_batch(tree, mesh: Mesh | None):
    """Place ``tree`` on ``mesh``: leaves whose leading axis is the batch (its size is
    taken from the first leaf with a leading axis) are split along it, the rest is
    replicated. A no-op without a mesh."""
    if mesh is None:
        return tree
    leaves = [x for x in jax.tree_util.tree_leaves(tree) if jnp.ndim(x) >= 1]
    if not leaves:
        return tree
    batch = int(jnp.shape(leaves[0])[0])
    if batch % device_count(mesh):
        raise ValueError(
            f"batch of {batch} does not divide over {device_count(mesh)} devices; pad it first"
        )
    split = NamedSharding(mesh, PartitionSpec(BATCH_AXIS))
    whole = NamedSharding(mesh, PartitionSpec())

    def put(x):
        x = jnp.asarray(x)
        on_axis = x.ndim >= 1 and x.shape[0] == batch
        return jax.device_put(x, split if on_axis else whole)

    return jax.tree_util.tree_map(put, tree)
