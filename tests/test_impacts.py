"""Impacts against analytic contact mechanics.

References: Hertz theory of elastic impact (Johnson, Contact Mechanics, 1985, sec. 11.4:
delta_max = (15 m* v^2 / (16 Y* sqrt(R*)))^(2/5), F_max = (4/3) Y* sqrt(R*) delta_max^1.5,
t_c = 2.9432 delta_max / v); rigid-body impact with Coulomb friction in gross sliding
(Brach 1991; Thornton 1997): v_t' = v_t - mu (1 + e) v_n, omega' = (5/2) mu (1 + e) v_n / r.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi import materials as mat
from jaxdpi.dem import DEMConfig

from dem_cases import R_API, no_gravity_params, record, sphere_on_wall, sphere_pair


def hertz_theory(m_star, r_star, y_star, v):
    delta_max = (15 * m_star * v**2 / (16 * y_star * np.sqrt(r_star))) ** 0.4
    f_max = 4 / 3 * y_star * np.sqrt(r_star) * delta_max**1.5
    return delta_max, f_max, 2.9432 * delta_max / v


def _elastic():
    return no_gravity_params(hamaker=0.0, restitution=1.0, mu_r=0.0)


def test_elastic_sphere_wall_impact_matches_hertz():
    v = 1.0
    sim, st = sphere_on_wall(v, params=_elastic(), gap=0.0, dt=1e-10)
    final, (delta, fz) = record(
        sim, st, 1200, lambda s: (R_API - s.particles.x[0, 2], s.force[0, 2])
    )
    delta, fz = np.asarray(delta), np.asarray(fz)
    m = float(st.particles.mass[0])
    y_star = float(mat.effective_young(1e9, 0.35, 1e9, 0.35))
    d_th, f_th, t_th = hertz_theory(m, R_API, y_star, v)
    assert delta.max() == pytest.approx(d_th, rel=0.01)
    assert fz.max() == pytest.approx(f_th, rel=0.01)
    assert np.sum(delta > 0) * sim.dt == pytest.approx(t_th, rel=0.01)
    assert float(final.particles.v[0, 2]) == pytest.approx(v, rel=1e-3)  # elastic


def test_elastic_sphere_sphere_impact_matches_hertz():
    v = 1.0
    sim, st = sphere_pair(v, params=_elastic(), gap=0.0, dt=1e-10)

    def obs(s):
        x = s.particles.x
        return 2 * R_API - (x[1, 0] - x[0, 0]), -s.force[0, 0]

    final, (delta, f) = record(sim, st, 1200, obs)
    delta, f = np.asarray(delta), np.asarray(f)
    m = float(st.particles.mass[0])
    y_star = float(mat.effective_young(1e9, 0.35, 1e9, 0.35))
    d_th, f_th, t_th = hertz_theory(m / 2, R_API / 2, y_star, v)
    assert delta.max() == pytest.approx(d_th, rel=0.01)
    assert f.max() == pytest.approx(f_th, rel=0.01)
    assert np.sum(delta > 0) * sim.dt == pytest.approx(t_th, rel=0.01)


@pytest.mark.parametrize("speed", [0.1, 0.5, 1.0])
def test_restitution_sphere_wall(speed):
    sim, st = sphere_on_wall(speed, params=no_gravity_params(hamaker=0.0), gap=0.0, dt=2e-10)
    final = sim.run(st, 1500)
    assert float(final.particles.v[0, 2]) / speed == pytest.approx(0.85, rel=0.01)


@pytest.mark.parametrize("speed", [0.1, 0.5, 1.0])
def test_restitution_sphere_sphere(speed):
    sim, st = sphere_pair(speed, params=no_gravity_params(hamaker=0.0), gap=0.0, dt=2e-10)
    final = sim.run(st, 1500)
    v = np.asarray(final.particles.v)
    assert (v[1, 0] - v[0, 0]) / speed == pytest.approx(0.85, rel=0.01)


@pytest.mark.parametrize("angle", [80.0, 85.0])
def test_oblique_wall_impact_gross_sliding_matches_coulomb_theory(angle):
    """At incidence tan(angle) > 3.5 mu (1 + e) the contact slides throughout."""
    mu, e, v_n = 0.45, 0.85, 0.5
    speed = v_n / np.cos(np.deg2rad(angle))
    params = no_gravity_params(hamaker=0.0, mu_s=mu, mu_r=0.0)
    sim, st = sphere_on_wall(
        speed,
        params=params,
        angle_deg=angle,
        gap=0.0,
        dt=2e-10,
        config=DEMConfig(skin=1e-5, rolling_model="none"),
    )
    final = sim.run(st, 1500)
    v_t = speed * np.sin(np.deg2rad(angle))
    v_after = np.asarray(final.particles.v[0])
    w_after = np.asarray(final.particles.omega[0])
    e_measured = v_after[2] / v_n
    assert e_measured == pytest.approx(e, rel=0.01)
    assert v_after[0] == pytest.approx(v_t - mu * (1 + e) * v_n, rel=0.02)
    # Friction at the contact point (below the centre) acts along -x; its torque
    # (0, 0, -r) x (-F, 0, 0) = (0, r F, 0) spins the sphere up about +y (rolling forward).
    assert w_after[1] == pytest.approx(2.5 * mu * (1 + e) * v_n / R_API, rel=0.02)
    assert abs(w_after[0]) < 1e-6 * abs(w_after[1]) and abs(w_after[2]) < 1e-6 * abs(w_after[1])


def test_gravity_free_fall():
    """Without contacts a particle follows x = x0 + v0 t + g t^2 / 2 (Verlet is exact)."""
    params = no_gravity_params(gravity=(0.0, 0.0, -9.81), hamaker=0.0)
    sim, st = sphere_on_wall(0.1, params=params, gap=1e-5, dt=1e-9)
    final = sim.run(st, 1000)
    t = 1e-6
    z0 = R_API + 1e-5
    assert float(final.particles.x[0, 2]) == pytest.approx(
        z0 - 0.1 * t - 0.5 * 9.81 * t**2, rel=1e-12
    )
    assert float(jnp.abs(final.particles.v[0, 2] + 0.1 + 9.81 * t)) < 1e-12
