"""The rolling-torque scaling option (``DEMConfig.scale_rolling``) on a representative
sphere, against rigid-body theory.

A representative particle of weight w has mass w m and inertia w I, and every contact
force and torque is multiplied by w (interactions.py), so it rolls like one primary:
a = (5/7) mu_r g (tests/test_rolling.py). With ``scale_rolling=False`` the rolling
torque alone stays that of one primary, mu_r F_n r with F_n = m g, so the deceleration
falls to (5/7) mu_r g / w. Both options are claimed in the README (the unscaled one is
the authors' inhaler tutorial's plain ``cdt``); each is tested here, for w = 4.
"""

import numpy as np
import pytest

from jaxdpi import materials as mat
from jaxdpi.dem import DEMConfig, PlaneWall, Simulation, make_particles

from dem_cases import R_API, no_gravity_params

WEIGHT = 4.0


@pytest.mark.parametrize("scale", [True, False])
def test_representative_sphere_rolls_with_the_scaled_or_unscaled_torque(scale):
    g, mu_r, v0 = 2e4, 0.05, 0.01
    m = float(mat.sphere_mass(R_API, 1520.0))
    y_star = float(mat.effective_young(1e9, 0.35, 1e9, 0.35))
    delta_eq = (3 * m * g / (4 * y_star * np.sqrt(R_API))) ** (2 / 3)  # per-primary Hertz
    p = make_particles(
        [[0.0, 0.0, R_API - delta_eq]],
        R_API,
        species=1,
        weight=WEIGHT,
        v=[[v0, 0, 0]],
        omega=[[0, v0 / R_API, 0]],
    )
    params = no_gravity_params(gravity=(0.0, 0.0, -g), hamaker=0.0, mu_r=mu_r)
    sim = Simulation(
        p,
        params,
        walls=(PlaneWall([0, 0, 0], [0, 0, 1]),),
        config=DEMConfig(skin=2e-6, rolling_model="cdt", scale_rolling=scale),
        dt=2e-9,
    )
    state = sim.run(sim.init_state(), 500)
    v1, t1 = float(state.particles.v[0, 0]), float(state.time)
    state = sim.run(state, 2500)
    v2, t2 = float(state.particles.v[0, 0]), float(state.time)
    expected = 5 / 7 * mu_r * g * (1.0 if scale else 1.0 / WEIGHT)
    # the same 3 % as the unweighted test (the Hertz overlap oscillates about delta_eq)
    assert (v1 - v2) / (t2 - t1) == pytest.approx(expected, rel=0.03)
    assert abs(v2 - float(state.particles.omega[0, 1]) * R_API) < 1e-3 * v2  # no slip
