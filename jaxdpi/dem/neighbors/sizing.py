"""Host-side sizing of pair lists: allocation, growth on overflow, per-member resizes.

Capacities are static under ``jit``, so sizes change only here, between compiled calls:
:func:`allocate_pair_lists` creates and sizes one list per species pair,
:func:`grow_until_fits` rebuilds and enlarges a list until nothing is dropped.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem.neighbors.pairs import PairList, _empty, build, build_staged, overflowed
from jaxdpi.dem.particles import Particles

_build_batch_jit = jax.jit(jax.vmap(build))


def _kept(a, capacity, fill):
    """``a`` (P, ...) cut or padded with ``fill`` to ``capacity`` rows (host side)."""
    keep = min(capacity, a.shape[0])
    return jnp.full((capacity,) + a.shape[1:], fill, a.dtype).at[:keep].set(a[:keep])


def _resize(pl: PairList, n, capacity, per_column) -> PairList:
    """Same list with new static sizes, histories kept, counters reset (host side)."""
    return dataclasses.replace(
        pl,
        i=_kept(pl.i, capacity, n),
        j=_kept(pl.j, capacity, n),
        xi=_kept(pl.xi, capacity, 0.0),
        roll=_kept(pl.roll, capacity, 0.0),
        count=jnp.zeros((), jnp.int32),
        max_occupancy=jnp.zeros((), jnp.int32),
        capacity=int(capacity),
        per_column=int(per_column),
    )


def _per_member(fn, tree, batched):
    """Apply a host-side (shape-changing) function to each batch member and restack."""
    if not batched:
        return fn(tree)
    size = jax.tree_util.tree_leaves(tree)[0].shape[0]
    members = [jax.tree_util.tree_map(lambda a, k=k: a[k], tree) for k in range(size)]
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *[fn(m) for m in members])


def rounded_capacity(capacity: int) -> int:
    """``capacity`` rounded up to a coarse grid: multiples of 32 up to 1024, above that
    steps of 1/16 of the power of two below it (at most ~6 % more slots).

    List sizes are array shapes, and every new shape compiles the programs again (an
    impact's first steps: ~17 s on the 2-core VM). Systems of one layout whose lists
    differ by a few pairs (another agglomerate of the same recipe, the next point of a
    sweep) then share their shapes and compiled programs. Extra slots are padding: they
    change no force (tests/test_list_regrowth.py).
    """
    capacity = int(capacity)
    step = 32 if capacity <= 1024 else 1 << (capacity.bit_length() - 5)
    return -(-capacity // step) * step


def grow_until_fits(pl: PairList, particles: Particles, margin: float, batched=False) -> PairList:
    """Rebuild ``pl``; while it overflows, enlarge its capacities and rebuild (host side).

    With ``batched=True`` the particles and list carry a leading batch axis and the
    largest need over the batch sets the new sizes.
    """
    n = particles.x.shape[-2]
    builder = _build_batch_jit if batched else build_staged
    while True:
        new = builder(pl, particles)
        count = int(np.max(np.asarray(new.count)))
        occ = int(np.max(np.asarray(new.max_occupancy)))
        if not bool(np.any(np.asarray(overflowed(new)))):
            return new
        capacity = max(pl.capacity, rounded_capacity(np.ceil(count * margin) + 8))
        per_column = (
            max(pl.per_column, int(np.ceil(occ * margin)) + 1) if pl.method == "cell" else 1
        )
        pl = _per_member(
            partial(_resize, n=n, capacity=capacity, per_column=per_column), pl, batched
        )


def allocate_pair_lists(particles: Particles, *, interactions, reach, skin, method, margin):
    """Create, size and build one PairList per interacting species pair (host side).

    Args:
        particles: concrete particles (unbatched) fixing the species layout.
        interactions: species pairs, e.g. ((0, 0), (0, 1), (1, 1)).
        reach: cohesion cutoff in units of R* (0 when cohesion is off).
        skin: Verlet skin (m).
        method: 'auto', 'brute' or 'cell'.
        margin: capacity head-room factor.

    Returns:
        A tuple of built PairLists (empty species pairs are skipped).
    """
    species = np.asarray(particles.species)
    radius = np.asarray(particles.radius)
    n = species.shape[0]
    lists = []
    for a, b in interactions:
        # Query = the smaller-particle species, so the API side is the sorted one.
        sa, sb = (b, a) if a < b else (a, b)
        query = np.flatnonzero(species == sa)
        target = np.flatnonzero(species == sb)
        half = sa == sb
        if query.size == 0 or target.size == 0 or (half and query.size < 2):
            continue  # no pair can ever form: skip the kernel altogether
        rq, rt = radius[query].max(), radius[target].max()
        cell = rq + rt + reach * rq * rt / (rq + rt) + skin
        use = method
        if method == "auto":
            use = "brute" if query.size * target.size <= 200_000 else "cell"
        pl = _empty(
            n,
            query,
            target,
            capacity=max(16, 4 * query.size) if use == "cell" else 16,
            half=half,
            method=use,
            cell_size=cell,
            per_column=8,
            reach=reach,
            skin=skin,
            name=f"{sa}-{sb}",
            species_i=sa,
            species_j=sb,
        )
        pl = grow_until_fits(pl, particles, margin)
        # Shrink to the need: the force kernel visits every slot, empty or not.
        per_column = int(np.ceil(int(pl.max_occupancy) * margin)) + 1 if use == "cell" else 1
        pl = _resize(pl, n, rounded_capacity(np.ceil(int(pl.count) * margin) + 8), per_column)
        lists.append(grow_until_fits(pl, particles, margin))
    return tuple(lists)
