"""jit / vmap / grad behaviour of the DEM."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi.dem import broadcast_params

from dem_cases import R_API, no_gravity_params, sphere_on_wall, with_params


def _cohesive_wall_case(n_speed=0.2):
    params = no_gravity_params(hamaker=1e-19, hamaker_wall=1e-19)
    return sphere_on_wall(n_speed, params=params, gap=2e-9, dt=1e-9, cohesive=True)


def test_vmap_over_eight_hamaker_constants_matches_individual_runs():
    sim, st = _cohesive_wall_case()
    hamakers = jnp.logspace(-21, -18, 8)
    batch = broadcast_params(sim.params, 8, hamaker_wall=hamakers)
    states = sim.init_batch([sim.particles] * 8, batch)
    out = sim.run_batch(states, 600, batch)
    vz = np.asarray(out.particles.v[:, 0, 2])
    # The batch is one compiled program; each member equals its own unbatched run.
    for k in (0, 5, 7):
        single = sim.run(st, 600, params=with_params(sim.params, hamaker_wall=hamakers[k]))
        assert vz[k] == pytest.approx(float(single.particles.v[0, 2]), rel=1e-12, abs=1e-15)
    # Stronger cohesion, slower rebound (monotone in A), the strongest sticks.
    assert np.all(np.diff(vz) < 0)


def test_grad_of_rebound_speed_wrt_hamaker_matches_finite_differences():
    sim, st = _cohesive_wall_case(0.2)
    roll = jax.jit(sim.rollout_fn(1200, chunk=100))

    def rebound(a):
        out = roll(with_params(sim.params, hamaker_wall=a), st)
        return out.particles.v[0, 2]

    a0 = 1e-19
    g = float(jax.grad(rebound)(jnp.asarray(a0)))
    h = 1e-3 * a0
    fd = float((rebound(a0 + h) - rebound(a0 - h)) / (2 * h))
    assert g < 0 and np.isfinite(g)
    assert g == pytest.approx(fd, rel=0.01)
    assert not bool(roll(sim.params, st).overflow)


def test_grad_at_contact_onset_is_the_one_sided_derivative():
    """Gradient wrt the approach speed v0 of a run that ends right as contact starts.

    With a 1 nm gap, dt = 1 ns and v0 = 0.5 m/s the second step ends exactly at contact
    (delta = 0): for v0 <= 0.5 the flight is ballistic, z = z0 - 3 v0 dt, while for
    v0 > 0.5 the contact force (its damping ~ delta^(1/4)) bends z. The gradient must be
    the finite one-sided derivative -3 dt, equal to the finite difference from below
    (round-off ~ 1e-16 z / h ~ 1e-18 m/(m/s) against 3e-9: rtol 1e-6); the difference
    from above must differ, or the case would not sit on the contact onset.
    """
    from jaxdpi.dem.integrate import verlet_step

    sim, st = sphere_on_wall(0.5, params=no_gravity_params(hamaker=0.0), gap=1e-9, dt=1e-9)

    def z_final(v0):
        s = eqx.tree_at(lambda s: s.particles.v, st, st.particles.v.at[0, 2].set(-v0))
        for _ in range(3):  # the second step makes first contact
            s = verlet_step(sim.params, sim.config, sim.walls, s, sim.dt)
        return s.particles.x[0, 2]

    g = float(jax.grad(z_final)(0.5))
    assert g == pytest.approx(-3 * sim.dt, rel=1e-12)
    z = jax.jit(z_final)
    h = 1e-4
    below = (float(z(0.5)) - float(z(0.5 - h))) / h
    above = (float(z(0.5 + h)) - float(z(0.5))) / h
    assert below == pytest.approx(g, rel=1e-6)
    assert above > 0.9 * g  # contact pushes back: z falls by less than ballistically


def test_new_parameter_values_do_not_recompile():
    sim, st = _cohesive_wall_case()
    traces = []

    def f(params, state):
        traces.append(1)
        return sim.rollout_fn(50, chunk=50)(params, state)

    jf = jax.jit(f)
    jf(sim.params, st).particles.x.block_until_ready()
    jf(with_params(sim.params, hamaker_wall=3e-20, restitution_wall=0.7, mu_s_wall=0.3), st)
    assert len(traces) == 1
    # The host driver reuses its compiled chunk for new parameter values too.
    sim.run(st, 10)
    n_before = sim._advance._cache_size()
    sim.run(st, 10, params=with_params(sim.params, hamaker_wall=2e-19))
    assert sim._advance._cache_size() == n_before


def test_jit_step_is_pure_and_repeatable():
    sim, st = _cohesive_wall_case()
    a = sim.run(st, 100)
    b = sim.run(st, 100)
    np.testing.assert_array_equal(np.asarray(a.particles.x), np.asarray(b.particles.x))
    assert float(a.particles.x[0, 2]) != float(st.particles.x[0, 2])
    assert R_API > 0


def test_batched_run_with_rebuilds_at_different_times_matches_single_runs():
    """Members need list rebuilds at different steps (different speeds, small skin);
    the frozen-member while loop must still give each member its own exact run."""
    from jaxdpi.dem import DEMConfig

    from dem_cases import sphere_on_wall as make

    speeds = [0.05, 0.2, 0.35, 0.5]
    sims = [make(s, gap=20e-9, dt=1e-9, config=DEMConfig(skin=4e-8)) for s in speeds]
    sim = sims[0][0]
    params = sim.params
    batch = broadcast_params(params, len(speeds))
    states = sim.init_batch([s.particles for s, _ in sims], batch)
    out = sim.run_batch(states, 400, batch, chunk_steps=150)
    assert sim.rebuild_count > 3
    for k, (s_k, st_k) in enumerate(sims):
        single = s_k.run(st_k, 400)
        np.testing.assert_allclose(
            np.asarray(out.particles.x[k]), np.asarray(single.particles.x), rtol=1e-13
        )
        np.testing.assert_allclose(
            np.asarray(out.particles.v[k]), np.asarray(single.particles.v), rtol=1e-10, atol=1e-12
        )
    assert float(out.particles.v[3, 0, 2]) > 0  # the fastest one has bounced


def test_init_batch_headroom_presizes_lists_and_leaves_the_run_unchanged():
    """``headroom`` only enlarges list capacities (padding), so a batched run must be
    identical to the run from default-sized lists; a factor below 1 is refused."""
    import pytest

    from jaxdpi.dem import DEMConfig, PlaneWall, Simulation, make_particles

    # four touching API in a row falling onto a cohesive wall: pair and wall lists
    x = [[k * 2 * R_API * 0.999, 0.0, R_API + 5e-9] for k in range(4)]
    p = make_particles(x, R_API, species=1, v=[[0.0, 0.0, -0.3]] * 4)
    sim = Simulation(
        p,
        no_gravity_params(hamaker=1e-19, hamaker_wall=1e-19),
        walls=(PlaneWall([0, 0, 0], [0, 0, 1], cohesive=True),),
        config=DEMConfig(skin=2e-6),
        dt=1e-9,
    )
    params = broadcast_params(sim.params, 3)
    members = [sim.particles] * 3
    plain = sim.init_batch(members, params)
    roomy = sim.init_batch(members, params, headroom=3.0)
    for a, b in zip(plain.pair_lists, roomy.pair_lists, strict=True):
        need = int(np.max(np.asarray(a.count)))
        assert b.i.shape[-1] >= 3 * need
    for wl in roomy.wall_lists:
        assert wl.idx.shape[-1] == sim.particles.x.shape[0]
    out_plain = sim.run_batch(plain, 200, params)
    out_roomy = sim.run_batch(roomy, 200, params)
    np.testing.assert_array_equal(
        np.asarray(out_plain.particles.x), np.asarray(out_roomy.particles.x)
    )
    with pytest.raises(ValueError, match="headroom"):
        sim.init_batch(members, params, headroom=0.5)
