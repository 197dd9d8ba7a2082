"""Species-aware Verlet pair lists with O(N) cell search (DESIGN.md "neighbour search").

Carriers are 14-35x larger than API, so one cell size cannot serve both. jaxdpi keeps
one :class:`PairList` per interacting species pair (API-API, API-carrier,
carrier-carrier), each with its own cell size. A list holds the pairs whose centres are
closer than ``r_i + r_j + reach * R* + skin`` (reach = van der Waals cutoff in units of
R*, 0 without cohesion), compacted into a flat array of fixed ``capacity``: the force
kernel only visits listed pairs, and Newton's third law is used (each pair once).

Fixed shapes under ``jit``: capacities are static. ``build`` reports how many pairs it
found (``count``) and the fullest cell column a query read (``max_occupancy``, against
``per_column``); the host driver compares them with the capacities (:func:`overflowed`)
and reallocates (:func:`grow_until_fits`), so a contact is never silently dropped.

Tangential and rolling histories live in the pair slots; a rebuild carries them over by
matching (i, j) keys.

Modules: :mod:`~.cells` (the spatial hash), :mod:`~.pairs` (:class:`PairList` and its
build), :mod:`~.sizing` (host-side allocation and growth), :mod:`~.wall_lists`
(:class:`WallList`, the same for walls).
"""

from jaxdpi.dem.neighbors.pairs import PairList, build, build_staged, overflowed
from jaxdpi.dem.neighbors.sizing import allocate_pair_lists, grow_until_fits
from jaxdpi.dem.neighbors.wall_lists import (
    WallList,
    allocate_wall_lists,
    build_wall,
    empty_wall_list,
    grow_wall_until_fits,
    resize_wall_list,
    wall_overflowed,
)

__all__ = [
    "PairList",
    "WallList",
    "allocate_pair_lists",
    "allocate_wall_lists",
    "build",
    "build_staged",
    "build_wall",
    "empty_wall_list",
    "grow_until_fits",
    "grow_wall_until_fits",
    "overflowed",
    "resize_wall_list",
    "wall_overflowed",
]
