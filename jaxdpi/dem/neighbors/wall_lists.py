"""Wall lists: the particles close enough to one wall to interact with it.

The wall counterpart of :mod:`~jaxdpi.dem.neighbors.pairs` (build, overflow check) and
:mod:`~jaxdpi.dem.neighbors.sizing` (host-side allocation and growth).
"""

from __future__ import annotations

import dataclasses
from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem.neighbors.pairs import _carry_history, _compact
from jaxdpi.dem.neighbors.sizing import _kept, _per_member, rounded_capacity
from jaxdpi.dem.particles import Particles


class WallList(eqx.Module):
    """Particles close enough to one wall to interact with it, with contact history.

    ``idx`` (P,) sorted particle indices (sentinel N in empty slots); ``xi``, ``roll``
    (P,3) histories; ``count`` (): particles found at the last build.
    """

    idx: jnp.ndarray
    xi: jnp.ndarray
    roll: jnp.ndarray
    count: jnp.ndarray
    capacity: int = eqx.field(static=True)
    reach: float = eqx.field(static=True)
    skin: float = eqx.field(static=True)


def build_wall(wl: WallList, wall, particles: Particles) -> WallList:
    """Rebuild a wall list: particles whose surface is within reach * r + skin of the wall."""
    n = particles.x.shape[0]
    d, _ = wall.distance(particles.x)
    r = particles.radius
    ok = particles.active & jnp.isfinite(d) & (d < r * (1.0 + wl.reach) + wl.skin)
    count, (idx,) = _compact(ok, (jnp.arange(n),), wl.capacity, n)
    xi, roll = _carry_history(wl.idx, wl.xi, wl.roll, idx, idx < n)
    return eqx.tree_at(lambda w: (w.idx, w.xi, w.roll, w.count), wl, (idx, xi, roll, count))


def empty_wall_list(n, capacity, reach, skin) -> WallList:
    return WallList(
        idx=jnp.full(capacity, n, jnp.int32),
        xi=jnp.zeros((capacity, 3)),
        roll=jnp.zeros((capacity, 3)),
        count=jnp.zeros((), jnp.int32),
        capacity=int(capacity),
        reach=float(reach),
        skin=float(skin),
    )


def resize_wall_list(wl: WallList, n, capacity) -> WallList:
    """Same wall list with a new capacity, histories kept, count reset (host side)."""
    return dataclasses.replace(
        wl,
        idx=_kept(wl.idx, capacity, n),
        xi=_kept(wl.xi, capacity, 0.0),
        roll=_kept(wl.roll, capacity, 0.0),
        count=jnp.zeros((), jnp.int32),
        capacity=int(capacity),
    )


def wall_overflowed(wl: WallList):
    return wl.count > wl.capacity


def _rounded_wall_capacity(capacity, n: int) -> int:
    """:func:`~jaxdpi.dem.neighbors.sizing.rounded_capacity`, but not past one slot per
    particle unless ``capacity`` itself asks for more (shared shapes, no wasted slots)."""
    return max(int(capacity), min(rounded_capacity(capacity), n))


def grow_wall_until_fits(
    wl: WallList, wall, particles: Particles, margin, batched=False
) -> WallList:
    """Rebuild; while the list overflows, enlarge it and rebuild (host side)."""
    n = particles.x.shape[-2]
    builder = _build_wall_batch_jit if batched else _build_wall_jit
    while True:
        new = builder(wl, wall, particles)
        if not bool(np.any(np.asarray(wall_overflowed(new)))):
            return new
        capacity = _rounded_wall_capacity(
            np.ceil(int(np.max(np.asarray(new.count))) * margin) + 8, n
        )
        wl = _per_member(partial(resize_wall_list, n=n, capacity=capacity), wl, batched)


_build_wall_jit = jax.jit(build_wall)
_build_wall_batch_jit = jax.jit(jax.vmap(build_wall, in_axes=(0, None, 0)))


def allocate_wall_lists(particles: Particles, walls, *, reach, skin, margin):
    """One sized and built WallList per wall (host side)."""
    n = particles.x.shape[0]
    out = []
    for wall in walls:
        wl = grow_wall_until_fits(empty_wall_list(n, 16, reach, skin), wall, particles, margin)
        # Room for the wall to gather more particles later (a settling pile, a tube).
        capacity = max(16, _rounded_wall_capacity(np.ceil(int(wl.count) * margin) + 8, n))
        out.append(grow_wall_until_fits(resize_wall_list(wl, n, capacity), wall, particles, margin))
    return tuple(out)
