"""The coupled step under jit, vmap and grad (central finite differences as reference)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi import cfd, coupling
from jaxdpi.cfd import StraightPipe
from jaxdpi.dem import DEMConfig, DEMParams, Simulation, make_particles


def _agglomerate(x0):
    """A 70 um carrier with two 5 um API touching it (slightly overlapping)."""
    rc, ra = 35e-6, 2.5e-6
    gap = -2e-9
    x = np.array([x0, x0 + [0, 0, rc + ra + gap], x0 + [0, rc + ra + gap, 0]])
    return make_particles(
        x=x, radius=[rc, ra, ra], density=1520.0, species=[0, 1, 1], weight=[1, 5, 5]
    )


def _pipe_setup(hamaker=1e-19):
    geom = StraightPipe(diameter=2e-3, length=2e-3)
    gp = coupling.with_variable_eps(
        cfd.straight_pipe(
            8, geometry=geom, mean_speed=1.0, nu=1.5e-5, rho=1.2, dt=5e-8, t_ramp=2e-6
        )
    )
    p = _agglomerate(np.array([1e-3, 0.0, 0.0]))
    dem_params = DEMParams.create(hamaker=hamaker, gravity=(0, 0, 0))
    dem_config = DEMConfig()
    sim = Simulation(p, dem_params, config=dem_config, dt=1e-9)
    setup = coupling.CoupledSetup(
        dem=dem_params,
        gas=gp,
        coupling=coupling.CouplingParams.create(),
        walls=(),
        dem_config=dem_config,
        config=coupling.CouplingConfig(substeps=5),  # DEM step 1e-8 s
    )
    return setup, sim.init_state()


def _observable(setup, dem, n_steps=2):
    st = coupling.advance(setup, coupling.init_state(setup, dem), n_steps)
    p = st.dem.particles
    m = p.total_mass
    return jnp.sum(m * p.v[:, 0]) / jnp.sum(m) + 1e3 * jnp.mean(p.v[1:, 2])


@pytest.mark.slow  # compiling the reverse pass takes ~1-3 min on 2 cores
def test_grad_matches_central_differences():
    setup, dem = _pipe_setup()

    def f(log_a, rate):
        s = eqx.tree_at(lambda q: (q.dem.hamaker, q.gas.inlet_rate), setup, (10.0**log_a, rate))
        return _observable(s, dem)

    f_jit = jax.jit(f)
    x0 = (-19.0, setup.gas.inlet_rate)
    g = jax.jit(jax.grad(f, argnums=(0, 1)))(*x0)
    h = (1e-4, 1e-4 * float(x0[1]))
    fd = (
        (f_jit(x0[0] + h[0], x0[1]) - f_jit(x0[0] - h[0], x0[1])) / (2 * h[0]),
        (f_jit(x0[0], x0[1] + h[1]) - f_jit(x0[0], x0[1] - h[1])) / (2 * h[1]),
    )
    for got, ref in zip(g, fd, strict=True):
        assert abs(float(ref)) > 0
        assert float(got) == pytest.approx(float(ref), rel=1e-4)


def test_vmap_over_parameter_sets_matches_single_runs():
    # Inlet ramp rate and Hamaker constant swept in one compiled call (pipe with inlet).
    setup, dem = _pipe_setup()
    rates = jnp.asarray([0.5, 1.0]) * setup.gas.inlet_rate
    hamakers = jnp.asarray([5e-20, 2e-19])

    def run(a, rate):
        s = eqx.tree_at(lambda q: (q.dem.hamaker, q.gas.inlet_rate), setup, (a, rate))
        st = coupling.advance(s, coupling.init_state(s, dem), 2)
        return st.dem.particles.v, st.gas.u[0]

    batched = jax.jit(jax.vmap(run))(hamakers, rates)
    single = jax.jit(run)
    for k in range(2):
        v, u = single(hamakers[k], rates[k])
        np.testing.assert_allclose(np.asarray(batched[0][k]), np.asarray(v), rtol=1e-10, atol=1e-15)
        np.testing.assert_allclose(np.asarray(batched[1][k]), np.asarray(u), rtol=1e-10, atol=1e-15)
    assert not np.allclose(np.asarray(batched[0][0]), np.asarray(batched[0][1]))
