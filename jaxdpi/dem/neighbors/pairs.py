"""Pair lists: the :class:`PairList` of one species pair and its jit-able build.

A build runs in three stages: candidate partners (every target, or the spatial hash of
:mod:`~jaxdpi.dem.neighbors.cells`), the candidates within the listing distance, and
the compacted list sorted by (i, j) with the contact histories carried over. The host
path (:func:`build_staged`) compiles the stages separately.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from jaxdpi.dem.neighbors.cells import _candidates_brute, _candidates_cell
from jaxdpi.dem.particles import Particles


class PairList(eqx.Module):
    """Flat list of interacting pairs (i, j) with per-pair contact history.

    Arrays (P = capacity): ``i``, ``j`` (P,) global particle indices, sorted by (i, j);
    empty slots hold the sentinel N (one past the last particle). ``xi``, ``roll`` (P,3)
    tangential (m) and rolling (rad) spring histories. ``count`` (): pairs found by the
    last build (> P means overflow). ``max_occupancy`` (): fullest cell column a query
    read at the last build (cell method; > ``per_column`` means overflow).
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
    per_column: int = eqx.field(static=True)  # candidate slots per column of 3 cells
    reach: float = eqx.field(static=True)
    skin: float = eqx.field(static=True)
    species_i: int = eqx.field(static=True, default=0)
    species_j: int = eqx.field(static=True, default=0)
    name: str = eqx.field(static=True, default="")


def _interaction_cutoff(r_i, r_j, reach, skin):
    """Centre distance (m) below which a pair is listed."""
    r_star = r_i * r_j / (r_i + r_j)
    return r_i + r_j + reach * r_star + skin


def _compact(mask, columns, capacity, fill):
    """Pack the entries of ``columns`` where ``mask`` holds into arrays of ``capacity``.

    Order is preserved; unused slots get ``fill``. Returns (count, packed columns);
    count > capacity means entries were dropped (overflow).

    Each output slot k gathers the (k+1)-th hit, found by a binary search in the running
    count of hits, instead of every entry scattering to its position: a cell list's mask
    holds many candidates per query (then 27 x per-cell, now 5-9 x per-column) of which
    well under 1 % are hits, and XLA:CPU runs the scatter over all of them serially
    (measured on the full-dose inhaler's API-API list, 491 400 candidates into 3906
    slots: the fused listing + packing took 40 ms with the scatter, 21.5 ms with this
    gather; same result, bit for bit).
    """
    if mask.shape[0] == 0:  # nothing to pack (e.g. no candidates at all)
        return jnp.zeros((), jnp.int32), tuple(jnp.full(capacity, fill, jnp.int32) for _ in columns)
    hits = jnp.cumsum(mask, dtype=jnp.int32)  # hits[k]: number of hits in mask[:k + 1]
    count = hits[-1]
    slot = jnp.arange(capacity, dtype=jnp.int32)
    source = jnp.minimum(jnp.searchsorted(hits, slot + 1, side="left"), mask.shape[0] - 1)
    filled = slot < count
    packed = tuple(
        jnp.where(filled, c.astype(jnp.int32)[source], jnp.int32(fill)) for c in columns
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
    """Stage 1 of a build: (Nq, C) candidate partners (-1 = none), whether each lies in
    the query's own cell, and the fullest column read (cell method)."""
    find = _candidates_brute if pl.method == "brute" else _candidates_cell
    return find(pl, particles.x, particles.active)


def _listed(pl: PairList, particles: Particles, cand, same_cell):
    """Stage 2: mask of candidates within the listing distance, with their (i, j).

    A half list holds each pair once as (min, max): a pair in one cell is read from both
    sides and kept from the lower index; a pair across cells is read from one side only
    (the half neighbourhood of :mod:`~.cells`) and ordered here.
    """
    x, r, active = particles.x, particles.radius, particles.active
    gi = jnp.broadcast_to(pl.query[:, None], cand.shape)
    gj = jnp.maximum(cand, 0)
    ok = (cand >= 0) & active[gi] & active[gj] & (gi != gj)
    if pl.half:
        once = gj > gi if same_cell is None else ~same_cell | (gj > gi)
        ok = ok & once
        gi, gj = jnp.minimum(gi, gj), jnp.maximum(gi, gj)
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
    cand, same_cell, max_occ = _candidate_pairs(pl, particles)
    ok, gi, gj = _listed(pl, particles, cand, same_cell)
    return _packed_list(pl, particles.x.shape[0], ok, gi, gj, max_occ)


# Host-side rebuilds run the three stages as separate compiled programs: XLA:CPU fuses
# the single-program version badly (measured 2.3x slower on the (b) benchmark lists).
_stage_candidates = jax.jit(_candidate_pairs)
_stage_listed = jax.jit(_listed)
_stage_packed = jax.jit(_packed_list, static_argnums=(1,))


def build_staged(pl: PairList, particles: Particles) -> PairList:
    """Same result as :func:`build`, faster on the host path (not traceable)."""
    cand, same_cell, max_occ = _stage_candidates(pl, particles)
    ok, gi, gj = _stage_listed(pl, particles, cand, same_cell)
    return _stage_packed(pl, particles.x.shape[0], ok, gi, gj, max_occ)


def overflowed(pl: PairList):
    """True where the list dropped pairs at its last build (works batched)."""
    over = pl.count > pl.capacity
    if pl.method == "cell":
        over = over | (pl.max_occupancy > pl.per_column)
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
    per_column,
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
        per_column=int(per_column),
        reach=float(reach),
        skin=float(skin),
        species_i=int(species_i),
        species_j=int(species_j),
        name=name,
    )
