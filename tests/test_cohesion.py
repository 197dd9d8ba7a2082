"""Cohesive contacts: pull-off force and equilibrium on a carrier.

Reference: with Hertz repulsion plus a saturated Hamaker attraction (a DMT-type
contact), the largest tensile load a contact can carry is reached at zero overlap and
equals the saturated van der Waals force F_po = F_vdw(A, s_min) (Gu et al. 2016 law,
PHYSICS.md section 3). A quasi-static pull below F_po must leave the API attached; a
pull above it must detach it.
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi.dem import DEMConfig, Simulation, make_particles
from jaxdpi.dem.forces import hamaker_sphere_sphere

from dem_cases import R_API, R_CARRIER, no_gravity_params

A, S_MIN = 1e-19, 1e-9


def _api_on_carrier():
    # Carrier made very heavy so it stays put; API starts touching it at zero overlap.
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, R_CARRIER + R_API]])
    p = make_particles(x, [R_CARRIER, R_API], density=[1520.0 * 1e6, 1520.0], species=[0, 1])
    params = no_gravity_params(hamaker=A, s_min=S_MIN)
    sim = Simulation(p, params, config=DEMConfig(skin=4e-6), dt=2e-9)
    return sim, sim.init_state()


def _pull(fraction, ramp_chunks=50, chunk=100, hold=3000):
    sim, st = _api_on_carrier()
    f_po = float(hamaker_sphere_sphere(A, S_MIN, R_API, R_CARRIER))
    st = sim.run(st, 2000)  # settle onto the carrier under cohesion
    for k in range(1, ramp_chunks + 1):
        pull = jnp.zeros((2, 3)).at[1, 2].set(fraction * f_po * k / ramp_chunks)
        st = eqx.tree_at(lambda s: s.external_force, st, pull)
        st = sim.run(st, chunk)
    st = sim.run(st, hold)
    x = np.asarray(st.particles.x)
    gap = x[1, 2] - x[0, 2] - R_CARRIER - R_API
    return gap, float(st.particles.v[1, 2])


def test_settles_into_compressive_equilibrium():
    sim, st = _api_on_carrier()
    st = sim.run(st, 4000)
    x = np.asarray(st.particles.x)
    overlap = R_CARRIER + R_API - (x[1, 2] - x[0, 2])
    # Equilibrium: Hertz force (4/3) Y* sqrt(R*) delta^1.5 balances F_vdw(s_min).
    r_star = R_API * R_CARRIER / (R_API + R_CARRIER)
    y_star = 1e9 / (2 * (1 - 0.35**2))
    f_po = float(hamaker_sphere_sphere(A, S_MIN, R_API, R_CARRIER))
    delta_eq = (3 * f_po / (4 * y_star * np.sqrt(r_star))) ** (2 / 3)
    assert overlap == pytest.approx(delta_eq, rel=0.01)


def test_pull_below_pull_off_force_stays_attached():
    gap, v = _pull(0.95)
    assert gap < 0.0  # still overlapping
    assert abs(v) < 1e-3


def test_pull_above_pull_off_force_detaches():
    gap, v = _pull(1.05)
    assert gap > 1e-7
    assert v > 0.0
