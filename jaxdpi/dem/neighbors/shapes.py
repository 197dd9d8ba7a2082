"""A DEM state's list sizes as data: read them (:func:`list_sizes`, JSON-ready) and
impose them (:func:`with_list_sizes`), for checkpoints and for joining batch parts."""

from __future__ import annotations

from functools import partial

import equinox as eqx

from jaxdpi.dem.neighbors.sizing import _per_member, _resize
from jaxdpi.dem.neighbors.wall_lists import resize_wall_list


def list_sizes(state) -> dict:
    """The static sizes of a DEM state's lists (they grow during a run), JSON-ready."""
    return {
        "pair_lists": [[pl.capacity, pl.per_column] for pl in state.pair_lists],
        "wall_lists": [wl.capacity for wl in state.wall_lists],
    }


def with_list_sizes(state, sizes: dict, batched: bool = False):
    """``state`` with its lists resized to ``sizes`` (a template for a checkpoint)."""
    n = state.particles.x.shape[-2]
    pairs = [[int(c), int(p)] for c, p in sizes["pair_lists"]]
    walls = [int(c) for c in sizes["wall_lists"]]
    if len(pairs) != len(state.pair_lists) or len(walls) != len(state.wall_lists):
        raise ValueError("the checkpoint's neighbour lists do not match this simulation's")
    lists = tuple(
        _per_member(partial(_resize, n=n, capacity=c, per_column=p), pl, batched)
        for pl, (c, p) in zip(state.pair_lists, pairs)
    )
    wall_lists = tuple(
        _per_member(partial(resize_wall_list, n=n, capacity=c), wl, batched)
        for wl, c in zip(state.wall_lists, walls)
    )
    return eqx.tree_at(lambda s: (s.pair_lists, s.wall_lists), state, (lists, wall_lists))
