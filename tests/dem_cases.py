"""Small DEM set-ups shared by the tests (not a test module)."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem import DEMConfig, DEMParams, PlaneWall, Simulation, make_particles
from jaxdpi.dem.integrate import needs_rebuild, verlet_step

R_API = 2.5e-6
R_CARRIER = 35e-6


def no_gravity_params(**kw):
    kw.setdefault("gravity", (0.0, 0.0, 0.0))
    return DEMParams.create(**kw)


def record(sim: Simulation, state, n_steps, observe, params=None):
    """Scan ``n_steps`` Verlet steps without rebuilds, returning observe(state) per step.

    Asserts that the lists stayed valid (no rebuild was due), so the record is exact.
    """
    params = sim.params if params is None else params

    @jax.jit
    def run(params, state):
        def body(s, _):
            need = needs_rebuild(sim.config, s, sim.dt)
            s = verlet_step(params, sim.config, sim.walls, s, sim.dt)
            return s, (observe(s), need)

        return jax.lax.scan(body, state, None, length=n_steps)

    final, (obs, need) = run(params, state)
    assert not bool(jnp.any(need)), "lists went stale during a recorded run; enlarge the skin"
    return final, obs


def sphere_on_wall(
    speed,
    *,
    radius=R_API,
    angle_deg=0.0,
    gap=1e-9,
    dt=2e-10,
    params=None,
    config=None,
    cohesive=False,
):
    """One sphere approaching the plane z = 0 at ``speed`` (m/s) along a direction
    ``angle_deg`` from the wall normal."""
    a = np.deg2rad(angle_deg)
    v = np.array([[speed * np.sin(a), 0.0, -speed * np.cos(a)]])
    p = make_particles([[0.0, 0.0, radius + gap]], radius, species=1, v=v)
    params = no_gravity_params(hamaker=0.0) if params is None else params
    config = DEMConfig(skin=2e-6) if config is None else config
    sim = Simulation(
        p, params, walls=(PlaneWall([0, 0, 0], [0, 0, 1], cohesive=cohesive),), config=config, dt=dt
    )
    return sim, sim.init_state()


def sphere_pair(speed, *, radius=R_API, gap=1e-9, dt=2e-10, params=None, config=None):
    """Two equal spheres approaching head-on along x, each at speed/2."""
    x = np.array([[-(radius + gap / 2), 0, 0], [radius + gap / 2, 0, 0]])
    v = np.array([[speed / 2, 0, 0], [-speed / 2, 0, 0]])
    p = make_particles(x, radius, species=1, v=v)
    params = no_gravity_params(hamaker=0.0) if params is None else params
    config = DEMConfig(skin=2e-6) if config is None else config
    sim = Simulation(p, params, config=config, dt=dt)
    return sim, sim.init_state()


def with_params(params, **values):
    names = tuple(values)
    return eqx.tree_at(
        lambda p: tuple(getattr(p, k) for k in names),
        params,
        tuple(jnp.asarray(values[k], jnp.float64) for k in names),
    )
