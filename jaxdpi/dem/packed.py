"""A batch of independent systems stepped as one system (the "packed" batch layout).

``vmap`` over B members runs every kernel once per member on the CPU when the kernel is
a custom call (the native contact laws are ``vmap_method="sequential"``), and small
systems pay per-kernel overhead B times. Packed, the members' particles are
concatenated into one system of B N particles and their pair and wall lists into one
list each, member k's indices shifted by k N, so that no pair spans two members and
one kernel serves all of them.

Packing is a relabelling, not a new neighbour search: the lists are the members' own,
built per member (``Simulation.rebuild``) and only concatenated here, inside the
compiled advance. Each member's slots keep their order, so every particle's force sums
its contacts in the same order as in its own run. The packed system shares one
parameter set (the pair laws take their constants per list, not per particle):
:func:`shared_params` says whether a batch's parameters allow it.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem import integrate
from jaxdpi.dem.integrate import DEMState

BATCH_LAYOUTS = ("auto", "packed", "vmap")  # Simulation.batch_layout, $JAXDPI_BATCH_LAYOUT


def shared_params(params_batch):
    """Member 0's parameters if every member of ``params_batch`` (leading axis B) has
    the same ones, else None (host side; compares the values)."""
    leaves = jax.tree_util.tree_leaves(params_batch)
    for leaf in leaves:
        a = np.asarray(leaf)
        if a.ndim == 0 or not np.array_equal(a, np.broadcast_to(a[:1], a.shape)):
            return None
    return jax.tree_util.tree_map(lambda a: a[0], params_batch)


def _shift(ix, n: int, b: int):
    """(B, P) member-local indices -> (B P,) packed ones; empty slots (>= n) -> B n."""
    offset = jnp.arange(b, dtype=ix.dtype)[:, None] * n
    return jnp.where(ix < n, ix + offset, b * n).reshape(-1)


def _flat(a):
    return a.reshape((-1,) + a.shape[2:])


def pack(states: DEMState) -> tuple[DEMState, tuple]:
    """One system from a stacked batch (leading axis B, equal ``step``), and what
    :func:`unpack` needs to undo it (the pair lists' slot orders).

    Pair lists: the packed slots are reordered so that the filled ones come first (each
    member's in its own order, members in order), so the packed ``i`` stays sorted as a
    list's must be. Wall lists are concatenated as they are.
    """
    b, n = states.particles.x.shape[:2]
    pair_lists, orders = [], []
    for pl in states.pair_lists:
        i, j = _shift(pl.i, n, b), _shift(pl.j, n, b)
        order = jnp.argsort(i >= b * n, stable=True)  # filled slots first, order kept
        orders.append(order)
        pair_lists.append(
            dataclasses.replace(
                pl,
                i=i[order],
                j=j[order],
                xi=_flat(pl.xi)[order],
                roll=_flat(pl.roll)[order],
                count=pl.count.sum(),
                max_occupancy=pl.max_occupancy.max(),
                query=_shift(pl.query, n, b),
                target=_shift(pl.target, n, b),
                capacity=pl.capacity * b,
            )
        )
    wall_lists = tuple(
        dataclasses.replace(
            wl,
            idx=_shift(wl.idx, n, b),
            xi=_flat(wl.xi),
            roll=_flat(wl.roll),
            count=wl.count.sum(),
            capacity=wl.capacity * b,
        )
        for wl in states.wall_lists
    )
    packed = DEMState(
        particles=jax.tree_util.tree_map(_flat, states.particles),
        force=_flat(states.force),
        torque=_flat(states.torque),
        pair_lists=tuple(pair_lists),
        wall_lists=wall_lists,
        x_build=_flat(states.x_build),
        external_force=_flat(states.external_force),
        step=states.step[0],
        time=states.time[0],
        overflow=states.overflow.any(),
    )
    return packed, tuple(orders)


def unpack(packed: DEMState, orders: tuple, like: DEMState) -> DEMState:
    """The stacked batch ``like`` (what was packed) advanced to ``packed``: particles,
    forces and list histories from ``packed``, the lists' slots as in ``like``."""
    b, n = like.particles.x.shape[:2]

    def split(a):
        return a.reshape((b, -1) + a.shape[1:])

    pair_lists = []
    for pl, new, order in zip(like.pair_lists, packed.pair_lists, orders):
        xi = jnp.zeros_like(new.xi).at[order].set(new.xi)  # back to the member slots
        roll = jnp.zeros_like(new.roll).at[order].set(new.roll)
        pair_lists.append(dataclasses.replace(pl, xi=split(xi), roll=split(roll)))
    wall_lists = tuple(
        dataclasses.replace(wl, xi=split(new.xi), roll=split(new.roll))
        for wl, new in zip(like.wall_lists, packed.wall_lists)
    )
    return dataclasses.replace(
        like,
        particles=jax.tree_util.tree_map(split, packed.particles),
        force=split(packed.force),
        torque=split(packed.torque),
        pair_lists=tuple(pair_lists),
        wall_lists=wall_lists,
        step=jnp.broadcast_to(packed.step, like.step.shape),
        time=jnp.broadcast_to(packed.time, like.time.shape),
    )


def advance_packed(params, config, geometry, states: DEMState, n_steps, dt):
    """:func:`jaxdpi.dem.integrate.advance_batch` for members sharing ``params`` (one
    unbatched parameter set), stepped as one packed system.

    Same rule: the batch stays in lock-step and stops as soon as any member needs a
    list rebuild (the packed system's largest displacement is the largest member's).
    Returns (states, stopped) with ``stopped`` of shape (B,).
    """
    packed, orders = pack(states)
    packed, stopped = integrate.advance(params, config, geometry, packed, n_steps, dt)
    return unpack(packed, orders, states), jnp.broadcast_to(stopped, states.step.shape)
