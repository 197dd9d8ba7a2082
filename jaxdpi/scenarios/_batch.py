"""Batched state set-up and a damped rollout for the microscale scenarios.

:func:`init_batch` is ``Simulation.init_batch`` with 2x list head-room (wall lists sized
for every particle).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem import integrate
from jaxdpi.dem.simulation import Simulation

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
    """Stacked, force-consistent states with 2x list head-room (see
    ``Simulation.init_batch``): impact fragments spread out, and growing lists mid-run
    costs a recompile."""
    return sim.init_batch(particles_list, params_batch, headroom=HEADROOM)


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
