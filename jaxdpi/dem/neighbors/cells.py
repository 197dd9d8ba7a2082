"""The spatial hash behind the cell method: integer cell keys and 27-cell candidate search.

Targets are sorted by the int64 key of their cell (side ``PairList.cell_size``); each
query looks up the 27 cells around its own and takes at most ``per_cell`` targets from
each, so a build costs O(N log N) instead of O(Nq Nt). ``max_occupancy`` reports the
fullest cell, which the host compares with ``per_cell`` (:func:`~.pairs.overflowed`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np

if TYPE_CHECKING:  # annotations only: pairs.py imports this module
    from jaxdpi.dem.neighbors.pairs import PairList

# 27 neighbour-cell offsets.
_OFFSETS = np.array(
    [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)], dtype=np.int64
)
_HASH_BITS = 20  # cell coordinates must lie in [-2^19, 2^19): +-0.5e6 cells per axis
_HASH_OFFSET = 1 << (_HASH_BITS - 1)
_NO_CELL = np.iinfo(np.int64).max  # key of inactive targets: sorts last, never matched


def _cell_hash(cells):
    """int64 key of integer cell coordinates (..., 3)."""
    c = cells + _HASH_OFFSET
    return (c[..., 0] << (2 * _HASH_BITS)) | (c[..., 1] << _HASH_BITS) | c[..., 2]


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
