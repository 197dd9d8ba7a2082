"""The spatial hash behind the cell method: integer cell keys and column-wise candidate search.

Targets are sorted by the int64 key of their cell (side ``PairList.cell_size``). The key
puts the z cell index in its lowest bits, so the three cells (cx, cy, cz-1..cz+1) of a
*column* hold consecutive keys and their targets sit side by side in the sorted order:
one binary search for each end of a column gives all its targets. A query reads the 9
columns around its cell, at most ``per_column`` targets from each (9 x per_column
candidates, against 27 x per-cell slots cell by cell: a column's fullest occupancy is well
under three times a cell's). A half list (one species with itself, each pair once) reads
only half the neighbourhood, 13 cells plus its own as 5 columns: the 4 columns
(cx+1, cy-1..cy+1) and (cx, cy+1), and its own column from cz to cz+1; partners in its
own cell are taken once by index order (``same_cell``). A build costs O(N log N)
instead of O(Nq Nt).

``max_occupancy`` reports the fullest column any active query reads, which the host
compares with ``per_column`` (:func:`~.pairs.overflowed`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np

if TYPE_CHECKING:  # annotations only: pairs.py imports this module
    from jaxdpi.dem.neighbors.pairs import PairList

_HASH_BITS = 20  # cell coordinates must lie in [-2^19, 2^19): +-0.5e6 cells per axis
_HASH_OFFSET = 1 << (_HASH_BITS - 1)
_NO_CELL = np.iinfo(np.int64).max  # key of inactive targets: sorts last, never matched

# Columns read by a query: (dx, dy, first dz, last dz).
_FULL_COLUMNS = np.array([(a, b, -1, 1) for a in (-1, 0, 1) for b in (-1, 0, 1)], dtype=np.int64)
# Half the neighbourhood: for every other cell exactly one of o, -o is read.
_HALF_COLUMNS = np.array(
    [(1, -1, -1, 1), (1, 0, -1, 1), (1, 1, -1, 1), (0, 1, -1, 1), (0, 0, 0, 1)], dtype=np.int64
)


def columns(half: bool) -> np.ndarray:
    """(C, 4) columns a query reads: (dx, dy, first dz, last dz) in cells."""
    return _HALF_COLUMNS if half else _FULL_COLUMNS


def candidates_per_query(pl: PairList) -> int:
    """Candidate slots one query reads per build (the build's cost scales with it)."""
    if pl.method != "cell":
        return int(pl.target.shape[0])
    return len(columns(pl.half)) * pl.per_column


def _cell_hash(cells):
    """int64 key of integer cell coordinates (..., 3)."""
    c = cells + _HASH_OFFSET
    return (c[..., 0] << (2 * _HASH_BITS)) | (c[..., 1] << _HASH_BITS) | c[..., 2]


def _candidates_brute(pl: PairList, x, active):
    """(Nq, Nt) candidate global indices: every target (one cell: ``same_cell`` None)."""
    cand = jnp.broadcast_to(pl.target[None, :], (pl.query.shape[0], pl.target.shape[0]))
    return cand, None, 0


def _candidates_cell(pl: PairList, x, active):
    """Candidates from the sorted spatial hash, read column by column.

    Returns:
        cand (Nq, C * per_column) global target indices (-1 = none); same_cell (same
        shape, half lists only, else None) True where the candidate lies in the query's
        own cell; and the fullest column read by an active query (compare with
        ``per_column``).
    """
    h = pl.cell_size
    xt = x[pl.target]
    key_t = _cell_hash(jnp.floor(xt / h).astype(jnp.int64))
    key_t = jnp.where(active[pl.target], key_t, _NO_CELL)
    order = jnp.argsort(key_t)
    sorted_key = key_t[order]
    sorted_target = pl.target[order]

    cols = columns(pl.half)
    cq = jnp.floor(x[pl.query] / h).astype(jnp.int64)  # (Nq, 3)
    own_key = _cell_hash(cq)
    base = cq[:, None, :2] + cols[None, :, :2]  # (Nq, C, 2)
    lo = jnp.concatenate([base, cq[:, None, 2:] + cols[None, :, 2:3]], axis=-1)
    hi = jnp.concatenate([base, cq[:, None, 2:] + cols[None, :, 3:4]], axis=-1)
    start = jnp.searchsorted(sorted_key, _cell_hash(lo).ravel(), side="left")
    end = jnp.searchsorted(sorted_key, _cell_hash(hi).ravel(), side="right")
    start, end = start.reshape(lo.shape[:2]), end.reshape(lo.shape[:2])  # (Nq, C)
    max_occ = jnp.max(jnp.where(active[pl.query][:, None], end - start, 0), initial=0)

    slot = start[..., None] + jnp.arange(pl.per_column)  # (Nq, C, M)
    hit = slot < end[..., None]
    slot = jnp.minimum(slot, pl.target.shape[0] - 1)
    cand = jnp.where(hit, sorted_target[slot], -1)
    n_q = pl.query.shape[0]
    same_cell = None
    if pl.half:
        same_cell = (sorted_key[slot] == own_key[:, None, None]).reshape(n_q, -1)
    return cand.reshape(n_q, -1), same_cell, max_occ
