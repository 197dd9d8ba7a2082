"""Species-aware Verlet pair lists with O(N) cell search (DESIGN.md "neighbour search").

Carriers are 14-35x larger than API, so one cell size cannot serve both. jaxdpi keeps
one :class:`PairList` per interacting species pair (API-API, API-carrier,
carrier-carrier), each with its own cell size. A list holds the pairs whose centres are
closer than ``r_i + r_j + reach * R* + skin`` (reach = van der Waals cutoff in units of
R*, 0 without cohesion), compacted into a flat array of fixed ``capacity``: the force
kernel only visits listed pairs, and Newton's third law is used (each pair once).

Fixed shapes under ``jit``: capacities are static. ``build`` reports how many pairs it
found (``count``) and the fullest cell (``max_occupancy``); the host driver compares
them with the capacities (:func:`overflowed`) and reallocates (:func:`allocate`), so a
contact is never silently dropped.

Tangential and rolling histories live in the pair slots; a rebuild carries them over by
matching (i, j) keys.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem.particles import Particles

# 27 neighbour-cell offsets.
_OFFSETS = np.array(
    [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)], dtype=np.int64
)
_HASH_BITS = 20  # cell coordinates must lie in [-2^19, 2^19): +-0.5e6 cells per axis
_HASH_OFFSET = 1 << (_HASH_BITS - 1)
_NO_CELL = np.iinfo(np.int64).max  # key of inactive targets: sorts last, never matched


class PairList(eqx.Module):
    """Flat list of interacting pairs (i, j) with per-pair contact history.

    Arrays (P = capacity): ``i``, ``j`` (P,) global particle indices, sorted by (i, j);
    empty slots hold the sentinel N (one past the last particle). ``xi``, ``roll`` (P,3)
    tangential (m) and rolling (rad) spring histories. ``count`` (): pairs found by the
    last build (> P means overflow). ``max_occupancy`` (): fullest cell seen (cell method).
    ``query``/``target`` (Nq,)/(Nt,): the global indices of the two species sets.
    """

    i: jnp.ndarray
    j: jnp.ndarray
    xi: jnp.ndarray
    roll: jnp.ndarray
    count: jnp.ndarray
    max_occupancy: jnp.ndarray
    query: jnp.ndarray
    target: jnp.ndarray
    capacity: int = eqx.field(static=True)
    half: bool = eqx.field(static=True)
    method: str = eqx.field(static=True)
    cell_size: float = eqx.field(static=True)
    per_cell: int = eqx.field(static=True)
    reach: float = eqx.field(static=True)
    skin: float = eqx.field(static=True)
    species_i: int = eqx.field(static=True, default=0)
    species_j: int = eqx.field(static=True, default=0)
    name: str = eqx.field(static=True, default="")


def _cell_hash(cells):
    """int64 key of integer cell coordinates (..., 3)."""
    c = cells + _HASH_OFFSET
    return (c[..., 0] << (2 * _HASH_BITS)) | (c[..., 1] << _HASH_BITS) | c[..., 2]


def _interaction_cutoff(r_i, r_j, reach, skin):
    """Centre distance (m) below which a pair is listed."""
    r_star = r_i * r_j / (r_i + r_j)
    return r_i + r_j + reach * r_star + skin


def _candidates_brute(pl: PairList, x):
    """(Nq, Nt) candidate global indices: every target."""
    return jnp.broadcast_to(pl.target[None, :], (pl.query.shape[0], pl.target.shape[0])), 0


def _candidates_cell(pl: PairList, x, active):
    """(Nq, 27 * per_cell) candidate indices from a sorted spatial hash (-1 = none)."""
    h = pl.cell_size
    xt = x[pl.target]
    key_t = _cell_hash(jnp.floor(xt / h).astype(jnp.int64))
    key_t = jnp.where(active[pl.target], key_t, _NO_CELL)
    order = jnp.argsort(key_t)
    sorted_key = key_t[order]
    sorted_target = pl.target[order]
    occupancy = jnp.searchsorted(sorted_key, sorted_key, side="right") - jnp.searchsorted(
        sorted_key, sorted_key, side="left"
    )
    max_occ = jnp.max(jnp.where(sorted_key == _NO_CELL, 0, occupancy))

    cq = jnp.floor(x[pl.query] / h).astype(jnp.int64)
    nb_key = _cell_hash(cq[:, None, :] + _OFFSETS[None, :, :])  # (Nq, 27)
    start = jnp.searchsorted(sorted_key, nb_key.ravel(), side="left").reshape(nb_key.shape)
    slot = start[..., None] + jnp.arange(pl.per_cell)  # (Nq, 27, M)
    inside = slot < pl.target.shape[0]  # clamped slots would repeat the last target
    slot = jnp.minimum(slot, pl.target.shape[0] - 1)
    hit = inside & (sorted_key[slot] == nb_key[..., None])
    cand = jnp.where(hit, sorted_target[slot], -1)
    return cand.reshape(pl.query.shape[0], -1), max_occ


def _compact(mask, columns, capacity, fill):
    """Pack the entries of ``columns`` where ``mask`` holds into arrays of ``capacity``.

    Order is preserved; unused slots get ``fill``. Returns (count, packed columns);
    count > capacity means entries were dropped (overflow).
    """
    pos = jnp.cumsum(mask) - 1
    count = jnp.sum(mask).astype(jnp.int32)
    dest = jnp.where(mask & (pos < capacity), pos, capacity)
    packed = tuple(
        jnp.full(capacity, fill, jnp.int32).at[dest].set(c.astype(jnp.int32), mode="drop")
        for c in columns
    )
    return count, packed


def _carry_history(old_key, old_xi, old_roll, new_key, new_valid):
    """Copy histories from old slots to new slots with the same (sorted) key."""
    where_old = jnp.clip(jnp.searchsorted(old_key, new_key), 0, old_key.shape[0] - 1)
    matched = (old_key[where_old] == new_key) & new_valid
    xi = jnp.where(matched[:, None], old_xi[where_old], 0.0)
    roll = jnp.where(matched[:, None], old_roll[where_old], 0.0)
    return xi, roll


def _candidate_pairs(pl: PairList, particles: Particles):
    """Stage 1 of a build: (Nq, C) candidate partners (-1 = none) and the fullest cell."""
    if pl.method == "brute":
        return _candidates_brute(pl, particles.x)
    return _candidates_cell(pl, particles.x, particles.active)


def _listed(pl: PairList, particles: Particles, cand):
    """Stage 2: mask of candidates within the listing distance, with their (i, j)."""
    x, r, active = particles.x, particles.radius, particles.active
    gi = jnp.broadcast_to(pl.query[:, None], cand.shape)
    gj = jnp.maximum(cand, 0)
    ok = (cand >= 0) & active[gi] & active[gj] & (gi != gj)
    if pl.half:
        ok = ok & (gj > gi)
    d2 = jnp.sum((x[gi] - x[gj]) ** 2, axis=-1)
    cutoff = _interaction_cutoff(r[gi], r[gj], pl.reach, pl.skin)
    return ok & (d2 < cutoff**2), gi, gj


def _packed_list(pl: PairList, n, ok, gi, gj, max_occ) -> PairList:
    """Stage 3: compact the listed pairs, sort them by (i, j), carry histories over."""
    count, (new_i, new_j) = _compact(ok.ravel(), (gi.ravel(), gj.ravel()), pl.capacity, n)
    # Sort by (i, j): i sorted speeds up the segment sums; keys allow history matching.
    key = new_i.astype(jnp.int64) * (n + 1) + new_j
    order = jnp.argsort(key)
    new_i, new_j, key = new_i[order], new_j[order], key[order]
    old_key = pl.i.astype(jnp.int64) * (n + 1) + pl.j
    xi, roll = _carry_history(old_key, pl.xi, pl.roll, key, new_i < n)
    return eqx.tree_at(
        lambda p: (p.i, p.j, p.xi, p.roll, p.count, p.max_occupancy),
        pl,
        (new_i, new_j, xi, roll, count, jnp.asarray(max_occ, jnp.int32)),
    )


def build(pl: PairList, particles: Particles) -> PairList:
    """Rebuild the list from current positions, carrying histories over (jit-able).

    Args:
        pl: the previous list (its static sizes are kept).
        particles: current particles.

    Returns:
        A new PairList; check :func:`overflowed` on the host afterwards.
    """
    cand, max_occ = _candidate_pairs(pl, particles)
    ok, gi, gj = _listed(pl, particles, cand)
    return _packed_list(pl, particles.x.shape[0], ok, gi, gj, max_occ)


# Host-side rebuilds run the three stages as separate compiled programs: XLA:CPU fuses
# the single-program version badly (measured 2.3x slower on the (b) benchmark lists).
_stage_candidates = jax.jit(_candidate_pairs)
_stage_listed = jax.jit(_listed)
_stage_packed = jax.jit(_packed_list, static_argnums=(1,))


def build_staged(pl: PairList, particles: Particles) -> PairList:
    """Same result as :func:`build`, faster on the host path (not traceable)."""
    cand, max_occ = _stage_candidates(pl, particles)
    ok, gi, gj = _stage_listed(pl, particles, cand)
    return _stage_packed(pl, particles.x.shape[0], ok, gi, gj, max_occ)


def overflowed(pl: PairList):
    """True where the list dropped pairs at its last build (works batched)."""
    over = pl.count > pl.capacity
    if pl.method == "cell":
        over = over | (pl.max_occupancy > pl.per_cell)
    return over


def _empty(
    n,
    query,
    target,
    *,
    capacity,
    half,
    method,
    cell_size,
    per_cell,
    reach,
    skin,
    name,
    species_i=0,
    species_j=0,
):
    return PairList(
        i=jnp.full(capacity, n, jnp.int32),
        j=jnp.full(capacity, n, jnp.int32),
        xi=jnp.zeros((capacity, 3)),
        roll=jnp.zeros((capacity, 3)),
        count=jnp.zeros((), jnp.int32),
        max_occupancy=jnp.zeros((), jnp.int32),
        query=jnp.asarray(query, jnp.int32),
        target=jnp.asarray(target, jnp.int32),
        capacity=int(capacity),
        half=bool(half),
        method=method,
        cell_size=float(cell_size),
        per_cell=int(per_cell),
        reach=float(reach),
        skin=float(skin),
        species_i=int(species_i),
        species_j=int(species_j),
        name=name,
    )


_build_batch_jit = jax.jit(jax.vmap(build))


def _kept(a, capacity, fill):
    """``a`` (P, ...) cut or padded with ``fill`` to ``capacity`` rows (host side)."""
    keep = min(capacity, a.shape[0])
    return jnp.full((capacity,) + a.shape[1:], fill, a.dtype).at[:keep].set(a[:keep])


def _resize(pl: PairList, n, capacity, per_cell) -> PairList:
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
        per_cell=int(per_cell),
    )


def _per_member(fn, tree, batched):
    """Apply a host-side (shape-changing) function to each batch member and restack."""
    if not batched:
        return fn(tree)
    size = jax.tree_util.tree_leaves(tree)[0].shape[0]
    members = [jax.tree_util.tree_map(lambda a, k=k: a[k], tree) for k in range(size)]
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *[fn(m) for m in members])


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
        capacity = max(pl.capacity, int(np.ceil(count * margin)) + 8)
        per_cell = max(pl.per_cell, int(np.ceil(occ * margin)) + 1) if pl.method == "cell" else 1
        pl = _per_member(partial(_resize, n=n, capacity=capacity, per_cell=per_cell), pl, batched)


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
            per_cell=8,
            reach=reach,
            skin=skin,
            name=f"{sa}-{sb}",
            species_i=sa,
            species_j=sb,
        )
        pl = grow_until_fits(pl, particles, margin)
        # Shrink to the need: the force kernel visits every slot, empty or not.
        per_cell = int(np.ceil(int(pl.max_occupancy) * margin)) + 1 if use == "cell" else 1
        pl = _resize(pl, n, int(np.ceil(int(pl.count) * margin)) + 8, per_cell)
        lists.append(grow_until_fits(pl, particles, margin))
    return tuple(lists)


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
        capacity = int(np.ceil(int(np.max(np.asarray(new.count))) * margin)) + 8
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
        capacity = max(16, int(np.ceil(int(wl.count) * margin)) + 8)
        out.append(grow_wall_until_fits(resize_wall_list(wl, n, capacity), wall, particles, margin))
    return tuple(out)
