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


@pytest.mark.parametrize("cap", ["liggghts", "total"])
def test_epsd2_cap_reads_the_tangential_caps_normal_force(cap):
    """A loaded epsd2 rolling spring on a contact whose damped Hertz force is attractive
    (fast separation): the cap is mu_r |F_n| R* in the authors' mode and zero in 'total'
    mode, which reads max(F_n, 0) like the tangential cap (docs/physics.md §2)."""
    import jax.numpy as jnp

    from jaxdpi.dem.forces import hertz_mindlin_contact

    r = R_API
    y_star = float(mat.effective_young(1e9, 0.35, 1e9, 0.35))
    g_star = 1e9 / (4 * (2 - 0.35) * (1 + 0.35))
    m_star = float(mat.sphere_mass(r, 1520.0)) / 2
    beta = np.log(0.5) / np.sqrt(np.log(0.5) ** 2 + np.pi**2)
    delta, v_sep, mu_r, r_star = 1e-9, 2.0, 0.05, r / 2
    one = lambda v: jnp.asarray([v], dtype=float)  # noqa: E731
    res = hertz_mindlin_contact(
        n=jnp.asarray([[0.0, 0.0, 1.0]]),
        delta=one(delta),
        v_rel=jnp.asarray([[0.0, 0.0, v_sep]]),
        omega_i=jnp.asarray([[1e3, 0.0, 0.0]]),
        omega_j=jnp.zeros((1, 3)),
        c_i=one(r - delta / 2),
        c_j=one(r - delta / 2),
        r_star=one(r_star),
        m_star=one(m_star),
        y_star=one(y_star),
        g_star=one(g_star),
        beta=one(beta),
        mu_s=0.45,
        mu_r=mu_r,
        xi=jnp.zeros((1, 3)),
        roll=jnp.asarray([[1.0, 0.0, 0.0]]),  # far past any cap
        dt=1e-9,
        rolling_model="epsd2",
        tangential_cap=cap,
    )
    f_n = float(res.normal_force[0])
    assert f_n < 0  # the dashpot has turned the Hertz force attractive
    torque = float(np.linalg.norm(res.rolling_torque_i[0]))
    expected = mu_r * abs(f_n) * r_star if cap == "liggghts" else 0.0
    assert torque == pytest.approx(expected, rel=1e-12, abs=1e-30)
