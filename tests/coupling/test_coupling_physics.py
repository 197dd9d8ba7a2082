"""Coupling validation: drag laws, the 29-point mapping, single-sphere analytic cases,
momentum conservation of gas + particles, representative equivalence.

References: Stokes' drag (dilute limit of every law); the exact root of drag = weight
(scipy brentq) for terminal settling; the drag-law ODE integrated by scipy (solve_ivp)
for a sphere relaxing into a uniform stream; Newton's third law in a closed periodic box.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from jaxdpi import cfd
from jaxdpi.coupling import drag, mapping
from jaxdpi.coupling import interpolate as ip
from jaxdpi.coupling import step as cs
from jaxdpi.dem import DEMConfig, DEMParams, Simulation, make_particles

RHO_AIR, NU_AIR = 1.2, 1.5e-5


# --- drag laws ------------------------------------------------------------


@pytest.mark.parametrize("law", sorted(drag.DRAG_LAWS))
def test_drag_laws_tend_to_stokes(law):
    # A lone sphere creeping through gas: F / (3 pi mu d u) -> 1 (Dallavalle's C_D: 0.96).
    f = float(drag.DRAG_LAWS[law](jnp.asarray(1e-9), jnp.asarray(1.0)))
    expected = 0.96 if law == "di_felice" else 1.0
    assert f == pytest.approx(expected, rel=2e-3)
    re = jnp.logspace(-6, 4, 41)[:, None]
    eps = jnp.linspace(0.3, 1.0, 8)[None, :]
    vals = np.asarray(drag.DRAG_LAWS[law](re, eps))
    assert np.all(np.isfinite(vals)) and np.all(vals > 0)
    # Denser beds drag more at the same Re.
    assert np.all(np.diff(vals, axis=1) < 0)


def test_wen_yu_matches_its_formula():
    d, eps, u = 70e-6, 0.8, np.array([[0.3, -0.1, 0.2]])
    re = eps * d * np.linalg.norm(u) / NU_AIR
    cd = 24 / re * (1 + 0.15 * re**0.687) * eps**-1.65
    f_expected = np.pi / 8 * d**2 * RHO_AIR * cd * np.linalg.norm(u) * u
    beta = drag.drag_coefficient("wen_yu", jnp.asarray([d]), jnp.asarray([eps]), u, RHO_AIR, NU_AIR)
    np.testing.assert_allclose(np.asarray(beta)[:, None] * u, f_expected, rtol=1e-12)


def test_drag_gradient_matches_finite_differences_at_and_off_zero_slip():
    """d beta / d u_rel: at zero slip beta depends on |u| only, so the central difference
    along each axis is exactly 0 and so must the gradient be (a plain norm gives nan).
    Off zero slip the central difference with h = 1e-5 m/s (|u| = 0.37 m/s) has a
    truncation error ~ (h/|u|)^2 ~ 1e-9 and a round-off ~ 1e-16 / h ~ 1e-11 relative,
    hence rtol 1e-7."""

    def beta(v):
        return drag.drag_coefficient(
            "wen_yu", jnp.asarray([5e-6]), jnp.asarray([1.0]), v[None], RHO_AIR, NU_AIR
        )[0]

    def central(u, h):
        return np.array([(beta(u + h * e) - beta(u - h * e)) / (2 * h) for e in jnp.eye(3)])

    g0 = np.asarray(jax.grad(beta)(jnp.zeros(3)))
    np.testing.assert_array_equal(g0, central(jnp.zeros(3), 1e-5))
    assert np.all(g0 == 0.0)
    u = jnp.array([0.3, -0.1, 0.2])
    g = np.asarray(jax.grad(beta)(u))
    assert np.all(g * np.asarray(u) > 0)  # faster slip, larger beta (inertial term)
    np.testing.assert_allclose(g, central(u, 1e-5), rtol=1e-7)


# --- interpolation and mapping ---------------------------------------------


def _box(n=6, h=0.5e-3, **kw):
    return cfd.periodic_box(
        (n, n, n), h, nu=NU_AIR, dt=kw.pop("dt", 1e-5), rho=RHO_AIR, variable_eps=True, **kw
    )


def test_trilinear_weights_transpose_and_exactness():
    gp = _box()
    cfg = gp.config
    rng = np.random.default_rng(1)
    x = jnp.asarray(rng.uniform(0, 6 * 0.5e-3, (50, 3)))
    for comp in (0, 1, 2, cs.ip.CENTRES):
        sten = ip.stencil(cfg, comp, x)
        np.testing.assert_allclose(np.asarray(sten.weight.sum(-1)), 1.0, rtol=0, atol=1e-14)
        f = jnp.asarray(rng.normal(size=sten.shape))
        v = jnp.asarray(rng.normal(size=50))
        lhs = float(jnp.vdot(ip.deposit(sten, v), f))
        rhs = float(jnp.vdot(v, ip.sample(sten, f)))
        assert lhs == pytest.approx(rhs, rel=1e-12)
    # A linear field is interpolated exactly (second order).
    g = np.array([3.0, -2.0, 5.0])
    cell_x = (np.arange(6) + 0.5) * 0.5e-3
    lin = sum(np.meshgrid(*(g[a] * cell_x for a in range(3)), indexing="ij"))
    inner = jnp.asarray(rng.uniform(0.5e-3, 2.4e-3, (20, 3)))
    got = ip.sample(ip.stencil(cfg, cs.ip.CENTRES, inner), jnp.asarray(lin))
    np.testing.assert_allclose(np.asarray(got), np.asarray(inner) @ g, rtol=1e-12)


def test_divided_mapping_conserves_volume_and_stays_in_cell():
    gp = _box()
    cfg = gp.config
    offsets = mapping.divided_offsets()
    assert offsets.shape == (29, 3)
    np.testing.assert_allclose(np.linalg.norm(offsets[1:15], axis=1), 0.6276)
    np.testing.assert_allclose(np.linalg.norm(offsets[15:], axis=1), 0.9085)
    rng = np.random.default_rng(2)
    x = jnp.asarray(rng.uniform(0, 3e-3, (40, 3)))
    r = jnp.asarray(rng.uniform(1e-6, 200e-6, 40))
    w = jnp.asarray(rng.integers(1, 30, 40).astype(float))
    vol = w * 4 / 3 * np.pi * r**3
    solid = mapping.solid_volume(cfg, mapping.point_cells(cfg, x, r), vol)
    assert float(solid.sum()) == pytest.approx(float(vol.sum()), rel=1e-14)
    # One sphere well inside cell (2, 3, 1): all its volume there.
    centre = jnp.asarray([[2.5e-3 - 0.25e-3, 3.5 * 0.5e-3, 1.5 * 0.5e-3]])
    one = mapping.solid_volume(
        cfg, mapping.point_cells(cfg, centre, jnp.asarray([35e-6])), jnp.asarray([1e-12])
    )
    assert float(one[4, 3, 1]) == pytest.approx(1e-12, rel=1e-14)
    assert float(jnp.sum(one)) == pytest.approx(1e-12, rel=1e-14)


# --- helpers for coupled runs ---------------------------------------------------


def _setup(gp, particles, dem_params=None, walls=(), dem_config=DEMConfig(cohesion=False), **cc):
    dem_params = DEMParams.create(gravity=(0, 0, 0)) if dem_params is None else dem_params
    sim = Simulation(particles, dem_params, walls=walls, config=dem_config, dt=1e-9)
    setup = cs.CoupledSetup(
        dem=dem_params,
        gas=gp,
        coupling=cs.CouplingParams.create(),
        walls=walls,
        dem_config=dem_config,
        config=cs.CouplingConfig(**cc),
    )
    return setup, sim.init_state()


def _mixed_particles(rng, n_carrier=6, n_api=8):
    x = rng.uniform(0.8e-3, 2.2e-3, (n_carrier + n_api, 3))
    x[:, 0] = np.linspace(0.3e-3, 2.7e-3, n_carrier + n_api)  # no initial contacts
    radius = np.r_[np.full(n_carrier, 35e-6), np.full(n_api, 2.5e-6)]
    species = np.r_[np.zeros(n_carrier, int), np.ones(n_api, int)]
    weight = np.r_[np.ones(n_carrier), np.full(n_api, 10.0)]
    v = rng.normal(0, 0.5, x.shape)
    return make_particles(x=x, radius=radius, density=1520.0, species=species, weight=weight, v=v)


@pytest.mark.parametrize("mode", ["substep", "held"])
def test_momentum_conserved_in_periodic_box(mode):
    # Closed periodic box, no walls, no gravity: gas + particles + the impulse in flight
    # conserve momentum to round-off (drag both ways, pressure-gradient force on).
    rng = np.random.default_rng(0)
    p = _mixed_particles(rng)
    setup, dem = _setup(_box(), p, substeps=10, drag_mode=mode)
    st0 = cs.init_state(setup, dem)
    st1 = eqx.filter_jit(cs.advance)(setup, st0, 6)
    m0, m1 = np.asarray(cs.total_momentum(setup, st0)), np.asarray(cs.total_momentum(setup, st1))
    transferred = np.abs(np.asarray(st1.dem.particles.momentum() - st0.dem.particles.momentum()))
    assert transferred.max() > 1e-13  # the gas really took momentum from the particles
    scale = float(np.abs(np.asarray(st0.dem.particles.momentum())).max())
    np.testing.assert_allclose(m1, m0, rtol=0, atol=1e-13 * scale)


def _single(radius, v=(0.0, 0.0, 0.0), centre=(2e-3, 2e-3, 2e-3)):
    return make_particles(x=[centre], radius=radius, density=1520.0, species=0, v=[v])


def _run_history(setup, st, n):
    step = eqx.filter_jit(cs.coupled_step)
    out = []
    for _ in range(n):
        st = step(setup, st)
        out.append(np.asarray(st.dem.particles.v[0]))
    return st, np.array(out)


def _eps_at(setup, st):
    cfg = setup.gas.config
    return float(ip.sample(ip.stencil(cfg, ip.CENTRES, st.dem.particles.x), st.gas.eps)[0])


def _wen_yu_terminal_speed(diameter, eps, load):
    """Speed [m/s] at which the Wen-Yu drag on a sphere at gas fraction eps equals load [N]
    (the exact root, scipy brentq)."""

    def balance(v):
        beta = drag.drag_coefficient(
            "wen_yu",
            jnp.asarray([diameter]),
            jnp.asarray([eps]),
            jnp.asarray([[0, 0, v]]),
            RHO_AIR,
            NU_AIR,
        )[0]
        return float(beta) * v - load

    return brentq(balance, 1e-8, 10.0, xtol=1e-14)


@pytest.mark.parametrize(
    "diameter,dt_gas,substeps,n_steps", [(70e-6, 2.5e-3, 10, 100), (5e-6, 1e-5, 10, 150)]
)
def test_terminal_settling_velocity(diameter, dt_gas, substeps, n_steps):
    # Still gas (one-way coupling), gravity -z; after > 10 relaxation times the sphere
    # falls at the speed where Wen-Yu drag balances its weight.
    gp = _box(n=4, h=2e-3, dt=dt_gas)
    r = diameter / 2
    p = _single(r, centre=(4e-3, 4e-3, 6e-3))
    dem_params = DEMParams.create(gravity=(0, 0, -9.81))
    setup, dem = _setup(gp, p, dem_params, substeps=substeps, two_way=False)
    st, hist = _run_history(setup, cs.init_state(setup, dem), n_steps)
    eps = _eps_at(setup, st)
    m = 1520.0 * 4 / 3 * np.pi * r**3
    v_t = _wen_yu_terminal_speed(diameter, eps, m * 9.81)
    assert -hist[-1, 2] == pytest.approx(v_t, rel=1e-2)
    assert abs(hist[-1, 2] - hist[-2, 2]) < 1e-4 * v_t  # steady


@pytest.mark.parametrize("drag_mode", ["held", "substep"])
def test_buoyancy_is_archimedes_force_on_particles_in_gas(drag_mode):
    # Still gas, gravity -z: with the buoyancy switch the held fluid force on a particle
    # at rest is exactly -rho_f V w g (V the primary volume, w the primaries it stands
    # for); off, it is zero (the gas pressure has no hydrostatic part).
    gp = _box(n=4, h=2e-3, dt=1e-5)
    g = np.array([0.0, 0.0, -9.81])
    x = [[4e-3, 4e-3, 4e-3], [2e-3, 6e-3, 3e-3]]
    radius, weight = np.array([35e-6, 2.5e-6]), np.array([1.0, 10.0])
    p = make_particles(x=x, radius=radius, density=1520.0, species=[0, 1], weight=weight)
    dem_params = DEMParams.create(gravity=tuple(g))
    expected = -RHO_AIR * (weight * 4 / 3 * np.pi * radius**3)[:, None] * g[None, :]
    for on in (True, False):
        setup, dem = _setup(gp, p, dem_params, buoyancy=on, drag_mode=drag_mode, two_way=False)
        st = cs.init_state(setup, dem)
        held = np.asarray(st.dem.external_force)
        np.testing.assert_allclose(held, expected if on else 0.0, rtol=1e-12, atol=1e-30)
        # the gas takes no reaction of it
        np.testing.assert_allclose(np.asarray(st.booked), 0.0, atol=1e-30)


def test_terminal_settling_velocity_with_buoyancy():
    # As test_terminal_settling_velocity (70 um carrier), with the buoyancy switch: the
    # sphere falls at the speed where Wen-Yu drag balances weight minus Archimedes force.
    gp = _box(n=4, h=2e-3, dt=2.5e-3)
    diameter = 70e-6
    r = diameter / 2
    p = _single(r, centre=(4e-3, 4e-3, 6e-3))
    dem_params = DEMParams.create(gravity=(0, 0, -9.81))
    setup, dem = _setup(gp, p, dem_params, substeps=10, two_way=False, buoyancy=True)
    st, hist = _run_history(setup, cs.init_state(setup, dem), 100)
    eps = _eps_at(setup, st)
    volume = 4 / 3 * np.pi * r**3
    apparent_weight = (1520.0 - RHO_AIR) * volume * 9.81

    v_t = _wen_yu_terminal_speed(diameter, eps, apparent_weight)
    v_no_buoyancy = _wen_yu_terminal_speed(diameter, eps, 1520.0 * volume * 9.81)
    # The two speeds differ by 8e-4 relative; the simulated speed must resolve that:
    # within 5 % of the difference (measured 1.3 %, the remaining transient after
    # 12.5 relaxation times, e^-12.5 = 4e-6 relative).
    assert -hist[-1, 2] == pytest.approx(v_t, rel=1e-2)
    assert abs(-hist[-1, 2] - v_t) < 0.05 * (v_no_buoyancy - v_t)


def test_relaxation_into_uniform_stream():
    # A sphere released at rest into a uniform 0.2 m/s stream follows the drag-law ODE.
    u0 = 0.2
    gp = _box(n=4, h=2e-3, dt=1e-5)
    u = (
        jnp.full(gp.config.face_shape(0), u0),
        jnp.zeros(gp.config.face_shape(1)),
        jnp.zeros(gp.config.face_shape(2)),
    )
    r, d = 2.5e-6, 5e-6
    p = _single(r, centre=(3e-3, 4e-3, 4e-3))
    # Drag re-evaluated every DEM step: the trajectory, not just the end state, is tested.
    setup, dem = _setup(gp, p, substeps=20, two_way=False, drag_mode="substep")
    st = cs.init_state(setup, dem, gas=cfd.init_state(gp, u=u))
    st, hist = _run_history(setup, st, 40)
    eps = _eps_at(setup, st)
    m = 1520.0 * 4 / 3 * np.pi * r**3

    def rhs(_, v):
        slip = u0 - v[0]
        beta = float(
            drag.drag_coefficient(
                "wen_yu",
                jnp.asarray([d]),
                jnp.asarray([eps]),
                jnp.asarray([[slip, 0, 0]]),
                RHO_AIR,
                NU_AIR,
            )[0]
        )
        return [beta * slip / m]

    t = 1e-5 * np.arange(1, 41)
    ref = solve_ivp(rhs, (0, t[-1]), [0.0], t_eval=t, rtol=1e-10, atol=1e-12).y[0]
    np.testing.assert_allclose(hist[:, 0], ref, rtol=1e-2, atol=1e-3 * u0)
    # The relaxation time the law predicts (Stokes-like here, Re << 1).
    tau = m / float(
        drag.drag_coefficient(
            "wen_yu",
            jnp.asarray([d]),
            jnp.asarray([eps]),
            jnp.asarray([[u0, 0, 0]]),
            RHO_AIR,
            NU_AIR,
        )[0]
    )
    k = int(np.argmin(np.abs(t - tau)))
    assert hist[k, 0] / u0 == pytest.approx(1 - np.exp(-t[k] / tau), rel=2e-2)


def test_representative_equals_primaries_for_the_gas():
    # N primaries at one position vs one representative of weight N: the same force,
    # the same gas source and the same epsilon; a DPM parcel of N gets the same force.
    n = 10
    gp = _box()
    x = np.array([[1.3e-3, 1.1e-3, 1.7e-3]])
    v = np.array([[0.3, -0.2, 0.1]])
    kw = dict(radius=2.5e-6, density=1520.0, species=1)
    prim = make_particles(x=np.repeat(x, n, 0), v=np.repeat(v, n, 0), **kw)
    rep = make_particles(x=x, v=v, weight=float(n), **kw)
    parcel = make_particles(x=x, v=v, radius=2.5e-6 * n ** (1 / 3), density=1520.0, species=1)
    u = tuple(
        jnp.asarray(np.random.default_rng(3).normal(0, 1, gp.config.face_shape(d)))
        for d in range(3)
    )
    gas = cfd.init_state(gp, u=u)
    setup = cs.CoupledSetup(
        dem=DEMParams.create(),
        gas=gp,
        coupling=cs.CouplingParams.create(),
        walls=(),
        dem_config=DEMConfig(),
        config=cs.CouplingConfig(),
    )
    out = {}
    for name, p, prims in (
        ("prim", prim, None),
        ("rep", rep, None),
        ("parcel", parcel, jnp.asarray([float(n)])),
    ):
        prims = p.weight if prims is None else prims
        ex = cs.gas_exchange(setup, gas, p, prims)
        gas_new = eqx.tree_at(
            lambda g: g.p, gas, jnp.asarray(np.random.default_rng(4).normal(0, 1, gp.config.shape))
        )
        f_drag, f_press = cs.particle_fluid_force(setup, gas_new, p, ex)
        out[name] = (ex, f_drag.sum(0), f_press.sum(0))
    for name in ("rep", "parcel"):
        np.testing.assert_allclose(out[name][1], out["prim"][1], rtol=1e-12)
    np.testing.assert_allclose(out["rep"][2], out["prim"][2], rtol=1e-12)
    a, b = out["prim"][0].forcing, out["rep"][0].forcing
    np.testing.assert_allclose(np.asarray(b.eps), np.asarray(a.eps), rtol=1e-14)
    for fa, fb in zip(a.drag_rate + a.drag_accel, b.drag_rate + b.drag_accel, strict=True):
        np.testing.assert_allclose(np.asarray(fb), np.asarray(fa), rtol=1e-12, atol=1e-300)
