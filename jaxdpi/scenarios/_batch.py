"""Batched state set-up and a damped rollout for the microscale scenarios.

:func:`init_batch` initialises member 0, gives every member its lists with 2x head-room
(wall lists sized for every particle), rebuilds them all in one batched call and checks
overlaps and forces batched: one compile. (``Simulation.init_batch`` now does the same
without the extra head-room.)
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem import integrate
from jaxdpi.dem.neighbors import _resize, build, resize_wall_list
from jaxdpi.dem.simulation import Simulation, _max_relative_overlap

_overlap_batch = jax.jit(jax.vmap(_max_relative_overlap, in_axes=(0, None)))
_count_batch = jax.jit(jax.vmap(build, in_axes=(None, 0)))
HEADROOM = 2.0  # pair-list capacity = HEADROOM x the largest initial need + 32


# The engine's batched list growth now works (per-member host resizes in
# ``neighbors.grow_until_fits``), so the scenarios use the plain Simulation.
BatchSimulation = Simulation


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
