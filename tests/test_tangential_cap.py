"""Coulomb cap of the history tangential force (DEMConfig.tangential_cap) against
rigid-body impact theory, and the tangential torque's lever arms.

Rigid-body reference (Maw, Barber & Fawcett 1976 in the rigid limit; Walton 1993;
Thornton 1997; Kruggel-Emden et al. 2008): a solid sphere (I = kappa m R^2,
kappa = 2/5) meets a plane at normal speed v_n with contact-point tangential velocity
V_0 = psi v_n (V = v_t - R omega x n). The normal impulse is J_n = (1 + e) m v_n. A
tangential impulse J_t changes V by -J_t (1 + 1/kappa) / m = -(7/2) J_t / m. Stopping
the slip takes J_t = (2/7) m V_0; Coulomb allows at most mu J_n. Hence

* gross sliding throughout when psi >= mu (1 + e) (1 + 1/kappa) = (7/2) mu (1 + e):
  J_t = mu (1 + e) m v_n, V' = V_0 - (7/2) mu (1 + e) v_n, and the contact-point
  restitution beta_t = -V'/V_0 = -1 + (7/2) mu (1 + e) / psi;
* sticking otherwise: V' = 0, beta_t = 0 (no tangential compliance in rigid theory).

The spin-only impacts below start with v_t = 0 and omega_y = -psi v_n / R (a sphere
dropped with spin), mu = 0.3, e = 0.5, v_n = 0.1 m/s, R = 2.5 um, Y = 1 GPa: the
peak overlap is 0.16 % of R, so the lever-arm shortening (R - delta) is negligible,
and (7/2) mu (1 + e) = 1.575. The results are converged in dt (halving dt = 0.2 ns
moves every beta_t by < 0.002).
"""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi.dem import DEMConfig, PlaneWall, make_particles
from jaxdpi.dem.integrate import needs_rebuild, verlet_step
from jaxdpi.dem.interactions import pair_forces, wall_forces
from jaxdpi.dem.neighbors import allocate_pair_lists, build_wall, empty_wall_list

from dem_cases import R_API, no_gravity_params, sphere_on_wall

MU, E, V_N, DT, STEPS = 0.3, 0.5, 0.1, 2e-10, 800  # the contact lasts about 600 steps
PSI_CRIT = 3.5 * MU * (1 + E)


def rigid_beta_t(psi):
    """Rigid-body contact-point tangential restitution for a solid sphere (see above)."""
    return -1.0 + PSI_CRIT / psi if psi >= PSI_CRIT else 0.0


@functools.cache
def _impacts(cap):
    """Compiled run for one cap mode, vmapped over psi: returns (beta_t, e, f) with f
    the (steps, 3) force record of each impact."""
    params = no_gravity_params(hamaker=0.0, mu_s=MU, mu_r=0.0, restitution=E)
    config = DEMConfig(skin=1e-5, rolling_model="none", tangential_cap=cap)
    sim, st = sphere_on_wall(V_N, params=params, gap=0.0, dt=DT, config=config)

    def one(psi):
        omega = jnp.zeros((1, 3)).at[0, 1].set(-psi * V_N / R_API)
        s = eqx.tree_at(lambda q: q.particles.omega, st, omega)

        def body(s, _):
            need = needs_rebuild(sim.config, s, sim.dt)
            s = verlet_step(sim.params, sim.config, sim.walls, s, sim.dt)
            return s, (s.force[0], need)

        s, (f, need) = jax.lax.scan(body, s, None, length=STEPS)
        v, w = s.particles.v[0], s.particles.omega[0]
        beta_t = -(v[0] - R_API * w[1]) / (psi * V_N)
        return beta_t, v[2] / V_N, f, jnp.any(need)

    run = jax.jit(jax.vmap(one))

    def measure(psis):
        beta_t, e, f, need = run(jnp.asarray(psis, jnp.float64))
        assert not bool(jnp.any(need)), "lists went stale during a recorded run"
        return np.asarray(beta_t), np.asarray(e), np.asarray(f), float(st.particles.mass[0])

    return measure


def test_gross_sliding_spinning_sphere_matches_rigid_body_theory():
    """psi = 10 (gross sliding): rigid theory beta_t = -0.8425, J_t = mu (1 + e) m v_n.

    'total' slides throughout at exactly mu max(F_n, 0), so J_t = mu J_rep with J_rep
    the repulsive part of the normal impulse (asserted to 1e-9). J_rep exceeds
    J_n = (1 + e) m v_n by the attractive tail of the damped Hertz force at the end of
    unloading (measured J_rep = 1.5503 m v_n against J_n = 1.4999 m v_n); rigid theory
    with J_rep in place of J_n then gives beta_t = -0.83722, and the measured -0.83734
    differs from it by the R - delta lever arm only. Against plain rigid theory the
    error is 0.0052 (tolerance 0.01: the tail's (7/2) mu (J_rep - J_n) / (m v_n psi)).

    'liggghts' puts 1.161 mu (1 + e) m v_n into the contact (dashpot on top of a
    spring still below the cap early on, where |F_t| reaches 30 mu |F_n|, and friction
    with |F_n| in the attractive tail): beta_t = -0.8173, error 0.0252, close to rigid
    theory only because psi is large (the excess enters beta_t as 1/psi).
    """
    psi = 10.0
    beta_rigid = rigid_beta_t(psi)
    out = {}
    for cap in ("liggghts", "total"):
        beta_t, e, f, m = _impacts(cap)([psi])
        assert e[0] == pytest.approx(E, abs=1e-3)
        j_t = -f[0, :, 0].sum() * DT  # the impulse on the sphere is along -x
        j_rep = np.maximum(f[0, :, 2], 0.0).sum() * DT
        out[cap] = (beta_t[0], j_t / (MU * (1 + E) * m * V_N), j_t, j_rep)
    beta_tot, _, j_t, j_rep = out["total"]
    assert j_t == pytest.approx(MU * j_rep, rel=1e-9)
    beta_rep = -1.0 + 3.5 * MU * j_rep / (m * V_N * psi)
    assert beta_tot == pytest.approx(beta_rep, abs=1e-3)
    assert beta_tot == pytest.approx(beta_rigid, abs=0.01)
    beta_lig, excess_lig, _, _ = out["liggghts"]
    assert excess_lig == pytest.approx(1.161, abs=0.005)
    assert beta_lig == pytest.approx(-0.8173, abs=0.002)
    assert abs(beta_tot - beta_rigid) < abs(beta_lig - beta_rigid)


def test_spinning_sphere_near_the_sliding_limit_total_cap_is_closer_to_rigid_body():
    """e = 0.5, psi = 2 and 3 (rigid theory: gross sliding, just above psi = 1.575).

    This is the issue's 'misses by up to 0.1'. Measured beta_t (rigid, liggghts, total):
    psi = 2: -0.2125, -0.0683, -0.1867 (errors 0.144 and 0.026);
    psi = 3: -0.4750, -0.3849, -0.4578 (errors 0.090 and 0.017).
    'total' still slides throughout, and its remaining error is the attractive tail
    (see the gross-sliding test); 'liggghts' over-brakes by 17-18 % of mu (1 + e) m v_n.
    """
    psis = [2.0, 3.0]
    lig = _impacts("liggghts")(psis)[0]
    tot = _impacts("total")(psis)[0]
    rigid = np.array([rigid_beta_t(p) for p in psis])
    np.testing.assert_allclose(lig, [-0.0683, -0.3849], atol=2e-3)
    np.testing.assert_allclose(tot, [-0.1867, -0.4578], atol=2e-3)
    assert np.all(np.abs(tot - rigid) < 0.03)
    assert np.all(np.abs(tot - rigid) < 0.25 * np.abs(lig - rigid))


def test_spinning_sphere_in_the_sticking_regime_recoils_in_both_modes():
    """e = 0.5, psi = 1 (rigid theory: sticking, beta_t = 0). Here 'total' is NOT closer.

    Measured beta_t: liggghts +0.0428, total +0.1720. Rigid theory has no tangential
    compliance; the history spring stores tangential energy and returns part of it
    (tangential recoil, beta_t > 0, as in Maw, Barber & Fawcett's elastic theory).
    Measured tangential impulses: liggghts 0.663, total 0.745 mu (1 + e) m v_n, against
    the 0.635 that stops the slip. A likely reading (not checked further): in
    'liggghts' the uncapped dashpot brakes the early slip and dissipates that energy,
    while 'total' lets the contact slip while F_n is small and then recoils more.
    Rigid-body theory is not the reference here; the values are pinned so that a change
    of either mode shows.
    """
    lig = _impacts("liggghts")([1.0])[0][0]
    tot = _impacts("total")([1.0])[0][0]
    assert lig == pytest.approx(0.0428, abs=2e-3)
    assert tot == pytest.approx(0.1720, abs=2e-3)


def test_default_cap_is_the_authors_liggghts_cap():
    assert DEMConfig().tangential_cap == "liggghts"


def _tangential(force, n):
    return force - np.sum(force * n, axis=-1, keepdims=True) * n


@pytest.mark.parametrize("cap", ["liggghts", "total"])
def test_wall_torque_lever_is_r_minus_delta(cap):
    """At a wall the tangential torque is -(R - delta) n x F_t: the contact point is on
    the wall surface, at the centre's distance d = R - delta from the centre."""
    normal = np.array([0.2, -0.3, 1.0]) / np.linalg.norm([0.2, -0.3, 1.0])
    delta = 2e-9
    wall = PlaneWall([0, 0, 0], normal)
    p = make_particles(
        [(R_API - delta) * normal],
        R_API,
        species=1,
        v=[[0.05, 0.02, -0.03]],
        omega=[[1e4, -3e4, 2e4]],
    )
    wl = build_wall(empty_wall_list(1, 1, 0.0, 1e-6), wall, p)
    wl = eqx.tree_at(lambda q: q.xi, wl, jnp.asarray([[3e-10, 1e-10, 0.0]]))
    config = DEMConfig(rolling_model="none", tangential_cap=cap)
    params = no_gravity_params(hamaker=0.0)
    force, torque, _ = eqx.filter_jit(wall_forces)(params, config, p, (wall,), (wl,), 1e-10)
    f_t = _tangential(np.asarray(force), normal)
    assert np.linalg.norm(f_t) > 1e-3 * np.linalg.norm(np.asarray(force))
    expected = -(R_API - delta) * np.cross(normal, f_t)
    np.testing.assert_allclose(np.asarray(torque), expected, rtol=1e-12, atol=0)


def test_pair_torque_lever_is_r_minus_half_delta():
    """Between spheres each torque is -(R - delta/2) n x F_t (contact point halfway
    through the overlap), with n from j to i and F_t the tangential force on i."""
    r = np.array([2.5e-6, 1.5e-6])
    delta = 3e-9
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.6, 0.8]]) * (r.sum() - delta)
    p = make_particles(
        x, r, species=1, v=[[0.02, 0.0, 0.01], [0.0, -0.03, 0.0]], omega=[[1e4, 0, 0], [0, 0, 2e4]]
    )
    (pl,) = allocate_pair_lists(
        p, interactions=((1, 1),), reach=0.0, skin=1e-6, method="brute", margin=1.3
    )
    config = DEMConfig(rolling_model="none", cohesion=False)
    params = no_gravity_params(hamaker=0.0)
    force, torque, _ = eqx.filter_jit(pair_forces)(params, config, p, pl, 1e-10)
    force, torque = np.asarray(force), np.asarray(torque)
    i, j = int(pl.i[0]), int(pl.j[0])
    n = (x[i] - x[j]) / np.linalg.norm(x[i] - x[j])
    f_t = _tangential(force[i], n)
    assert np.linalg.norm(f_t) > 1e-3 * np.linalg.norm(force[i])
    np.testing.assert_allclose(torque[i], -(r[i] - delta / 2) * np.cross(n, f_t), rtol=1e-12)
    np.testing.assert_allclose(torque[j], -(r[j] - delta / 2) * np.cross(n, f_t), rtol=1e-12)


def test_impact_spec_and_the_microscale_schema_carry_the_cap_to_the_engine():
    from jaxdpi.cli.microscale import schema
    from jaxdpi.scenarios import _impact_setup
    from jaxdpi.scenarios.agglomerate import AgglomerateSpec
    from jaxdpi.scenarios.impact import ImpactSpec

    spec = AgglomerateSpec(factor=13)
    sim = _impact_setup._impact_simulation(
        spec, "wall", 2e-6, 2e-9, False, 1.0, tangential_cap="total"
    )
    assert sim.config.tangential_cap == "total"
    with pytest.raises(ValueError, match="tangential_cap must be one of"):
        ImpactSpec(tangential_cap="coulomb")
    assert "tangential_cap" in schema()["impact"]
