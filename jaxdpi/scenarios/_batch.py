"""Batched state set-up and a damped rollout for the microscale scenarios.

``Simulation.init_batch`` initialises every member on its own, so members whose lists
get different capacities each compile the initial-force and overlap kernels (several
seconds per distinct size on CPU). :func:`init_batch` instead initialises member 0,
gives every member its lists, rebuilds them all in one batched call (growing the
capacities to the largest need) and checks overlaps and forces batched: one compile.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem import integrate
from jaxdpi.dem.neighbors import _empty, _resize, build, overflowed, resize_wall_list
from jaxdpi.dem.simulation import Simulation, _max_relative_overlap

_overlap_batch = jax.jit(jax.vmap(_max_relative_overlap, in_axes=(0, None)))
_count_batch = jax.jit(jax.vmap(build, in_axes=(None, 0)))
_build_batch = jax.jit(jax.vmap(build))
HEADROOM = 2.0  # pair-list capacity = HEADROOM x the largest initial need + 32


def _resize_stacked(pl, n, capacity, per_cell):
    """``_resize`` for a list with a leading batch axis (host side).

    (``neighbors.grow_until_fits(batched=True)`` vmaps ``_resize``, which converts traced
    index arrays with numpy and fails; see MICRO_NOTES.md.)
    """
    b = pl.i.shape[0]
    one = _empty(
        n,
        np.asarray(pl.query[0]),
        np.asarray(pl.target[0]),
        capacity=capacity,
        half=pl.half,
        method=pl.method,
        cell_size=pl.cell_size,
        per_cell=per_cell,
        reach=pl.reach,
        skin=pl.skin,
        name=pl.name,
        species_i=pl.species_i,
        species_j=pl.species_j,
    )
    big = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (b,) + a.shape), one)
    keep = min(capacity, pl.capacity)
    return eqx.tree_at(
        lambda p: (p.i, p.j, p.xi, p.roll),
        big,
        tuple(
            getattr(big, f).at[:, :keep].set(getattr(pl, f)[:, :keep])
            for f in ("i", "j", "xi", "roll")
        ),
    )


class BatchSimulation(Simulation):
    """A Simulation whose batched list growth works (see :func:`_resize_stacked`)."""

    def rebuild(self, state, batched=False):
        if not batched:
            return super().rebuild(state, batched)
        new = self._rebuild_batch(self.walls, state)
        if not bool(np.any(np.asarray(new.overflow))):
            return new
        n = state.particles.x.shape[-2]
        lists = []
        for pl in state.pair_lists:
            built = _build_batch(pl, state.particles)
            while bool(np.any(np.asarray(overflowed(built)))):
                cap = int(np.ceil(int(np.max(np.asarray(built.count))) * HEADROOM)) + 32
                occ = int(np.max(np.asarray(built.max_occupancy)))
                per_cell = (
                    max(pl.per_cell, int(np.ceil(occ * HEADROOM)) + 1) if pl.method == "cell" else 1
                )
                pl = _resize_stacked(pl, n, max(cap, pl.capacity), per_cell)
                built = _build_batch(pl, state.particles)
            lists.append(pl)
        state = eqx.tree_at(lambda s: s.pair_lists, state, tuple(lists))
        # wall lists are sized to hold every particle by init_batch: they cannot overflow
        return self._rebuild_batch(
            self.walls, eqx.tree_at(lambda s: s.overflow, state, jnp.zeros_like(state.overflow))
        )


def stack(trees):
    """Stack a list of identical pytrees along a new leading axis."""
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *trees)


def unstack(tree, k):
    """Member ``k`` of a stacked pytree."""
    return jax.tree_util.tree_map(lambda a: a[k], tree)


def init_batch(sim: Simulation, particles_list, params_batch):
    """Stacked, force-consistent states for ``particles_list`` (same species layout).

    Raises ValueError naming the member and particles of an initial overlap above the
    simulation's ``overlap_tolerance``.
    """
    particles_list = list(particles_list)
    ref = np.asarray(particles_list[0].species)
    for k, p in enumerate(particles_list):
        if p.x.shape != particles_list[0].x.shape or not np.array_equal(np.asarray(p.species), ref):
            raise ValueError(f"batch member {k} has a different particle layout from member 0")
    s0 = sim.init_state(particles_list[0], unstack(params_batch, 0))
    n = s0.particles.x.shape[0]
    stacked_p = stack(particles_list)
    # Size every list once for the whole batch (one compile per size): pair lists with
    # head-room over the largest initial need, wall lists for every particle.
    lists = []
    for pl in s0.pair_lists:
        need = int(np.max(np.asarray(_count_batch(pl, stacked_p).count)))
        most = pl.query.shape[0] * pl.target.shape[0]
        cap = min(int(np.ceil(need * HEADROOM)) + 32, most if not pl.half else most // 2 + 1)
        lists.append(_resize(pl, n, max(cap, 8), pl.per_cell))
    walls = tuple(resize_wall_list(wl, n, n) for wl in s0.wall_lists)
    s0 = eqx.tree_at(lambda s: (s.pair_lists, s.wall_lists), s0, (tuple(lists), walls))
    states = stack(
        [eqx.tree_at(lambda s: (s.particles, s.x_build), s0, (p, p.x)) for p in particles_list]
    )
    states = sim.rebuild(states, batched=True)
    worst, where = _overlap_batch(states, sim.walls)
    worst = np.asarray(worst)
    k = int(np.argmax(worst))
    if worst[k] > sim.overlap_tolerance:
        i, j = (int(v) for v in np.asarray(where)[k])
        other = f"particle {j}" if j >= 0 else f"wall {-2 - j}"
        raise ValueError(
            f"batch member {k}: initial overlap between particle {i} and {other} is "
            f"{worst[k]:.3g} of the smaller radius (overlap_tolerance {sim.overlap_tolerance:.3g})"
        )
    return sim._refresh_batch(params_batch, sim.config, sim.walls, states, sim.dt)


def _damped_scan(params, config, geometry, state, n_steps: int, dt, rate):
    """``n_steps`` Verlet steps, each followed by v, omega *= exp(-rate dt).

    Returns (state, stale): ``stale`` is True if a list rebuild became due (the lists
    are not rebuilt here; the caller must then fall back or shorten the run).
    """
    factor = jnp.exp(-rate * dt)

    def body(carry, _):
        s, stale = carry
        stale = stale | integrate.needs_rebuild(config, s, dt)
        s = integrate.verlet_step(params, config, geometry, s, dt)
        p = eqx.tree_at(
            lambda q: (q.v, q.omega),
            s.particles,
            (s.particles.v * factor, s.particles.omega * factor),
        )
        return (eqx.tree_at(lambda q: q.particles, s, p), stale), None

    (state, stale), _ = jax.lax.scan(body, (state, jnp.zeros((), bool)), None, length=n_steps)
    return state, stale


_damped_batch = jax.jit(
    jax.vmap(_damped_scan, in_axes=(0, None, None, 0, None, None, 0)), static_argnums=(1, 4)
)


def damped_run_batch(sim: Simulation, states, params_batch, n_steps: int, rate):
    """Batched damped relaxation (damping ``rate`` in 1/s, scalar or (B,)).

    Raises RuntimeError if a particle moved more than skin/2 (lists would be stale).
    """
    b = np.asarray(states.step).shape[0]
    rate = jnp.broadcast_to(jnp.asarray(rate, jnp.float64), (b,))
    states = sim._refresh_batch(params_batch, sim.config, sim.walls, states, sim.dt)
    out, stale = _damped_batch(
        params_batch, sim.config, sim.walls, states, int(n_steps), sim.dt, rate
    )
    if bool(np.any(np.asarray(stale))):
        raise RuntimeError(
            "damped relaxation moved a particle by more than skin/2; increase DEMConfig.skin"
        )
    sim.check_finite(out)
    return out
