"""The host side of a DEM run: chunks of compiled steps and the list rebuilds between them.

A compiled advance (:func:`jaxdpi.dem.integrate.advance`) stops early when a particle
moved half the skin; :func:`chunk_loop` then rebuilds the lists on the host
(``Simulation.rebuild``: :func:`rebuild_host`, or one batched program), growing any that
overflowed (:func:`grow_lists`), and checks the state for NaN/Inf after every call. This
is the ``advance_chunk`` of :meth:`jaxdpi.dem.simulation.Simulation.chunk_fn`.
"""

from __future__ import annotations

import os

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem import packed
from jaxdpi.dem.integrate import DEMState
from jaxdpi.dem.neighbors import (
    build_staged,
    grow_until_fits,
    grow_wall_until_fits,
    overflowed,
    wall_overflowed,
)
from jaxdpi.dem.neighbors.wall_lists import _build_wall_jit


def chunk_loop(sim, params, chunk_steps: int, target: int, batched: bool):
    """``advance_chunk(state) -> state`` for ``sim`` (a Simulation): ``chunk_steps`` steps,
    fewer at ``target``; see :meth:`~jaxdpi.dem.simulation.Simulation.chunk_fn`."""
    chunk_steps, target = int(chunk_steps), int(target)
    last_rebuild_step = [None]
    layout = [None]  # the batch's layout, decided at the first call (needs the state)

    def advance_chunk(state):
        end = np.minimum(np.asarray(state.step) + chunk_steps, target)
        while True:
            remaining = end - np.asarray(state.step)
            if np.all(remaining <= 0):
                return state
            todo = int(np.max(remaining))
            if batched:
                if layout[0] is None:
                    layout[0] = batch_layout(sim.batch_layout, params, state)
                if isinstance(layout[0], str):  # "vmap"
                    state, stopped = sim._advance_batch(
                        params, sim.config, sim.walls, state, todo, sim.dt
                    )
                else:  # one parameter set for the whole packed system
                    state, stopped = sim._advance_packed(
                        layout[0], sim.config, sim.walls, state, todo, sim.dt
                    )
            else:
                state, stopped = sim._advance(params, sim.config, sim.walls, state, todo, sim.dt)
            sim.check_finite(state)
            stopped = np.asarray(stopped)
            if np.any(stopped):
                steps = np.asarray(state.step)
                last = last_rebuild_step[0]
                stalled = stopped & (steps == last) if last is not None else stopped & False
                if np.any(stalled):
                    raise RuntimeError(
                        "a particle moved more than skin/2 "
                        f"({sim.config.skin / 2:.3g} m) in one step at step {int(steps[stalled].ravel()[0])}: "
                        "the time step is too large for the velocities, or increase DEMConfig.skin"
                    )
                state = sim.rebuild(state, batched)
                last_rebuild_step[0] = np.asarray(state.step).copy()

    return advance_chunk


def batch_layout(requested: str, params_batch, states: DEMState):
    """``"vmap"``, or the shared (unbatched) parameters when the batch is to be packed
    (:mod:`jaxdpi.dem.packed`): ``"packed"`` requires shared parameters, ``"auto"`` packs
    when they are shared and the batch sits on one device (a sharded batch keeps vmap,
    which needs no data moved between devices). ``$JAXDPI_BATCH_LAYOUT`` (``packed`` or
    ``vmap``) overrides ``"auto"``, as ``$JAXDPI_PAIR_KERNEL`` does for the kernels."""
    if requested == "auto":
        requested = os.environ.get("JAXDPI_BATCH_LAYOUT", "auto") or "auto"
        if requested not in packed.BATCH_LAYOUTS:
            raise ValueError(
                f"$JAXDPI_BATCH_LAYOUT must be one of {', '.join(packed.BATCH_LAYOUTS)}, "
                f"got {requested!r}"
            )
    if requested == "vmap":
        return "vmap"
    shared = packed.shared_params(params_batch)
    if requested == "packed":
        if shared is None:
            raise ValueError(
                "batch_layout='packed' needs one parameter set for every member; this "
                "batch's members differ in their parameters (use 'auto' or 'vmap')"
            )
        return shared
    sharding = getattr(states.particles.x, "sharding", None)
    on_one_device = sharding is None or len(sharding.device_set) == 1
    return shared if shared is not None and on_one_device else "vmap"


def rebuild_host(walls, state: DEMState) -> DEMState:
    """Unbatched rebuild through the staged (faster on CPU) list builds."""
    p = state.particles
    lists = tuple(build_staged(pl, p) for pl in state.pair_lists)
    wall_lists = tuple(_build_wall_jit(wl, w, p) for w, wl in zip(walls, state.wall_lists))
    over = any(bool(overflowed(pl)) for pl in lists) or any(
        bool(wall_overflowed(wl)) for wl in wall_lists
    )
    return eqx.tree_at(
        lambda s: (s.pair_lists, s.wall_lists, s.x_build, s.overflow),
        state,
        (lists, wall_lists, p.x, jnp.asarray(over)),
    )


def grow_lists(state: DEMState, walls, margin: float, batched: bool) -> DEMState:
    """``state`` with every list rebuilt and enlarged until none overflows (host side)."""
    grown = tuple(
        grow_until_fits(pl, state.particles, margin, batched=batched) for pl in state.pair_lists
    )
    grown_walls = tuple(
        grow_wall_until_fits(wl, wall, state.particles, margin, batched=batched)
        for wl, wall in zip(state.wall_lists, walls)
    )
    return eqx.tree_at(
        lambda s: (s.pair_lists, s.wall_lists, s.x_build, s.overflow),
        state,
        (grown, grown_walls, state.particles.x, jnp.zeros_like(state.overflow)),
    )
