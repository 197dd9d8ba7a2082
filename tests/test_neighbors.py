"""Neighbour lists: no contact is ever dropped, histories survive rebuilds."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi.dem import DEMConfig, Simulation, make_particles
from jaxdpi.dem.forces import hamaker_sphere_sphere
from jaxdpi.dem.neighbors import overflowed

from dem_cases import R_API, R_CARRIER, no_gravity_params


def reference_static_forces(x, r, hamaker, s_min, young=1e9, nu=0.35):
    """Independent O(N^2) numpy reference: Hertz elastic + saturated Hamaker force for
    particles at rest (no damping, no friction), cutoff at R*."""
    y_star = young / (2 * (1 - nu**2))
    n = len(x)
    f = np.zeros((n, 3))
    for i in range(n):
        for j in range(i + 1, n):
            d = x[i] - x[j]
            dist = np.linalg.norm(d)
            e = d / dist
            gap = dist - r[i] - r[j]
            r_star = r[i] * r[j] / (r[i] + r[j])
            fmag = 0.0
            if gap < 0:
                fmag += 4 / 3 * y_star * np.sqrt(r_star) * (-gap) ** 1.5
            if gap < r_star:
                fmag -= float(hamaker_sphere_sphere(hamaker, max(gap, s_min), r[i], r[j]))
            f[i] += fmag * e
            f[j] -= fmag * e
    return f


def _cloud(n_api, spread, seed):
    rng = np.random.default_rng(seed)
    x = [np.zeros(3)]
    while len(x) < n_api + 1:
        c = rng.uniform(-spread, spread, 3)
        rad = [R_CARRIER] + [R_API] * (len(x) - 1)
        if all(np.linalg.norm(c - q) > rq + R_API + 5e-9 for q, rq in zip(x, rad)):
            x.append(c)
    return np.array(x)


@pytest.mark.parametrize("method", ["cell", "brute"])
def test_every_pair_is_evaluated_after_overflow_and_growth(method):
    """Start a loose cloud (small lists), compress it into a dense one: the lists
    overflow at a rebuild, are reallocated, and the forces then equal an all-pairs
    reference."""
    x0 = _cloud(60, 60e-6, seed=1)
    # Particles drift towards the carrier (no forces on them matter for the check).
    v0 = -x0 * 2e3
    p = make_particles(x0, [R_CARRIER] + [R_API] * 60, species=[0] + [1] * 60, v=v0)
    params = no_gravity_params(hamaker=1e-19)
    cfg = DEMConfig(skin=1e-6, neighbor_method=method, capacity_margin=1.0)
    sim = Simulation(p, params, config=cfg, dt=2e-9)
    st = sim.init_state()
    caps0 = [pl.capacity for pl in st.pair_lists]
    # Move everybody closer without dynamics: shrink positions by 45 %.
    import equinox as eqx

    x1 = x0 * 0.55
    st = eqx.tree_at(lambda s: s.particles.x, st, jnp.asarray(x1))
    st = sim.rebuild(st)
    caps1 = [pl.capacity for pl in st.pair_lists]
    assert sim.regrow_count >= 1 and sum(caps1) > sum(caps0)
    zero_v = eqx.tree_at(
        lambda s: (s.particles.v, s.particles.omega), st, (jnp.zeros_like(st.particles.v),) * 2
    )
    forces = sim._refresh(params, cfg, (), zero_v, sim.dt).force
    ref = reference_static_forces(x1, np.asarray(p.radius), 1e-19, 1e-9)
    np.testing.assert_allclose(np.asarray(forces), ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())
    assert np.count_nonzero(np.linalg.norm(ref, axis=1)) > 10


def test_cell_and_brute_lists_agree():
    x = _cloud(80, 50e-6, seed=2)
    p = make_particles(x, [R_CARRIER] + [R_API] * 80, species=[0] + [1] * 80)
    params = no_gravity_params(hamaker=1e-19)
    out = []
    for method in ("cell", "brute"):
        sim = Simulation(p, params, config=DEMConfig(neighbor_method=method), dt=2e-9)
        st = sim.init_state()
        out.append(
            (
                {(int(a), int(b)) for pl in st.pair_lists for a, b in zip(pl.i, pl.j) if a < 81},
                st.force,
            )
        )
    assert out[0][0] == out[1][0] and len(out[0][0]) > 5
    np.testing.assert_allclose(np.asarray(out[0][1]), np.asarray(out[1][1]), rtol=1e-12)


def test_history_survives_rebuilds():
    """A sticking, rolling API pair gives the same trajectory whether its lists are
    rebuilt every few steps (tiny skin) or never (large skin)."""
    x = np.array([[0.0, 0.0, 0.0], [2 * R_API - 2e-9, 0.0, 0.0]])
    v = np.array([[0.0, 0.02, 0.0], [0.0, -0.02, 0.0]])
    p = make_particles(x, R_API, species=1, v=v)
    params = no_gravity_params(hamaker=1e-19)
    results = []
    for skin in (2e-9, 5e-6):
        sim = Simulation(p, params, config=DEMConfig(skin=skin), dt=2e-9)
        st = sim.run(sim.init_state(), 3000, chunk_steps=500)
        results.append((st, sim.rebuild_count))
    (fine, n_fine), (coarse, n_coarse) = results
    assert n_fine > 10 and n_coarse == 0
    assert float(jnp.max(jnp.abs(fine.pair_lists[0].xi))) > 0  # tangential spring loaded
    np.testing.assert_allclose(
        np.asarray(fine.particles.x), np.asarray(coarse.particles.x), rtol=1e-13
    )
    np.testing.assert_allclose(
        np.asarray(fine.particles.omega), np.asarray(coarse.particles.omega), rtol=1e-9, atol=1e-6
    )


def test_batched_lists_grow_when_one_member_overflows():
    import equinox as eqx

    x0 = _cloud(40, 50e-6, seed=4)
    p = make_particles(x0, [R_CARRIER] + [R_API] * 40, species=[0] + [1] * 40)
    params = no_gravity_params(hamaker=1e-19)
    sim = Simulation(p, params, config=DEMConfig(capacity_margin=1.0), dt=2e-9)
    from jaxdpi.dem import broadcast_params

    batch = broadcast_params(params, 2)
    states = sim.init_batch([p, p], batch)
    squeezed = jnp.stack([jnp.asarray(x0), jnp.asarray(x0 * 0.6)])  # member 1 gets denser
    states = eqx.tree_at(lambda s: s.particles.x, states, squeezed)
    grown = sim.rebuild(states, batched=True)
    assert sim.regrow_count == 1
    assert sum(pl.capacity for pl in grown.pair_lists) > sum(
        pl.capacity for pl in states.pair_lists
    )
    single = Simulation(p, params, config=DEMConfig(), dt=2e-9)
    member = eqx.tree_at(lambda s: s.particles.x, single.init_state(), jnp.asarray(x0 * 0.6))
    member = single.rebuild(member)
    f_batch = sim._refresh_batch(batch, sim.config, (), grown, sim.dt).force[1]
    f_single = single._refresh(params, single.config, (), member, single.dt).force
    np.testing.assert_allclose(np.asarray(f_batch), np.asarray(f_single), rtol=1e-12, atol=1e-20)


def _lists_by_method(x, radius, species, active, half, per_column):
    """The same species pair listed by brute force and by the cell columns."""
    from jaxdpi.dem.neighbors.pairs import _empty, build

    p = make_particles(x, radius, species=species)
    p = eqx.tree_at(lambda q: q.active, p, jnp.asarray(active))
    n = x.shape[0]
    spec = np.asarray(species)
    query = np.flatnonzero(spec == 1)
    target = query if half else np.flatnonzero(spec == 0)
    cut = 2 * R_API + 1.0 * R_API / 2 + 1e-6 if half else R_API + R_CARRIER + 1e-6
    out = {}
    for method in ("brute", "cell"):
        pl = _empty(
            n, query, target, capacity=4 * n, half=half, method=method, cell_size=cut,
            per_column=per_column, reach=1.0 if half else 0.0, skin=1e-6, name="t",
        )
        out[method] = build(pl, p)
    return out


@pytest.mark.parametrize("half", [True, False])
def test_cell_columns_list_exactly_the_brute_force_pairs(half):
    """Column-wise cell search (half neighbourhood for one species with itself) against
    every-target brute force: the same (i, j) in the same slots, bit for bit, with some
    particles inactive and the cloud spread over negative and positive cells."""
    rng = np.random.default_rng(7)
    n_api = 400
    x_api = rng.uniform(-25e-6, 25e-6, (n_api, 3))
    x_car = rng.uniform(-60e-6, 60e-6, (20, 3))  # overlaps do not matter to a list
    x = np.vstack([x_car, x_api])
    radius = np.r_[np.full(20, R_CARRIER), np.full(n_api, R_API)]
    species = np.r_[np.zeros(20, int), np.ones(n_api, int)]
    active = rng.random(x.shape[0]) > 0.1
    lists = _lists_by_method(x, radius, species, active, half, per_column=400)
    brute, cell = lists["brute"], lists["cell"]
    assert int(brute.count) == int(cell.count) and int(cell.count) > 50
    assert not bool(overflowed(cell)) and not bool(overflowed(brute))
    np.testing.assert_array_equal(np.asarray(cell.i), np.asarray(brute.i))
    np.testing.assert_array_equal(np.asarray(cell.j), np.asarray(brute.j))
    valid = np.asarray(cell.i) < x.shape[0]
    assert np.all(np.asarray(cell.i)[valid] < np.asarray(cell.j)[valid]) or not half


def test_a_full_cell_column_is_an_overflow_and_its_count_is_the_need():
    """``max_occupancy`` is the fullest column a query read: with that many slots per
    column the list is complete; with one fewer, ``overflowed`` says so."""
    rng = np.random.default_rng(3)
    x = np.vstack([[[200e-6, 0, 0]], rng.uniform(-15e-6, 15e-6, (150, 3))])
    radius = np.r_[R_CARRIER, np.full(150, R_API)]
    species = np.r_[0, np.ones(150, int)]
    active = np.ones(151, bool)
    need = int(_lists_by_method(x, radius, species, active, True, 1)["cell"].max_occupancy)
    assert need > 1
    exact = _lists_by_method(x, radius, species, active, True, need)
    assert not bool(overflowed(exact["cell"]))
    np.testing.assert_array_equal(np.asarray(exact["cell"].j), np.asarray(exact["brute"].j))
    short = _lists_by_method(x, radius, species, active, True, need - 1)["cell"]
    assert bool(overflowed(short))
