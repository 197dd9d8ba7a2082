"""Rolling resistance against rigid-body theory.

A sphere rolling without slip on a plane under gravity g, resisted by a torque of
constant magnitude M = mu_r F_n R* (F_n = m g, R* = r for a wall), decelerates at
a = M r / (I + m r^2) = (5/7) mu_r g (I = 2/5 m r^2). The cdt model applies that torque
directly; the epsd2 spring reaches the same limit torque after a short elastic phase.
"""

import numpy as np
import pytest

from jaxdpi import materials as mat
from jaxdpi.dem import DEMConfig, PlaneWall, Simulation, make_particles

from dem_cases import R_API, no_gravity_params


@pytest.mark.parametrize("model", ["cdt", "epsd2"])
def test_rolling_sphere_decelerates_at_five_sevenths_mu_r_g(model):
    g, mu_r, v0 = 2e4, 0.05, 0.01
    m = float(mat.sphere_mass(R_API, 1520.0))
    y_star = float(mat.effective_young(1e9, 0.35, 1e9, 0.35))
    delta_eq = (3 * m * g / (4 * y_star * np.sqrt(R_API))) ** (2 / 3)  # resting Hertz overlap
    p = make_particles(
        [[0.0, 0.0, R_API - delta_eq]], R_API, species=1, v=[[v0, 0, 0]], omega=[[0, v0 / R_API, 0]]
    )
    params = no_gravity_params(gravity=(0.0, 0.0, -g), hamaker=0.0, mu_r=mu_r)
    sim = Simulation(
        p,
        params,
        walls=(PlaneWall([0, 0, 0], [0, 0, 1]),),
        config=DEMConfig(skin=2e-6, rolling_model=model),
        dt=2e-9,
    )
    state = sim.run(sim.init_state(), 500)  # let the epsd2 spring load
    v1, t1 = float(state.particles.v[0, 0]), float(state.time)
    state = sim.run(state, 2500)
    v2, t2 = float(state.particles.v[0, 0]), float(state.time)
    decel = (v1 - v2) / (t2 - t1)
    assert decel == pytest.approx(5 / 7 * mu_r * g, rel=0.03)
    # Still rolling without slip: surface speed at the contact ~ 0.
    slip = v2 - float(state.particles.omega[0, 1]) * R_API
    assert abs(slip) < 1e-3 * v2
