"""The fused C++ pair and wall kernels (jaxdpi/native) against the JAX laws they restate.

References: :func:`jaxdpi.dem.interactions._pair_forces_xla` and ``_wall_law_xla``, the
validated JAX laws (their force laws have their own analytic tests). The native kernel must give the same forces,
torques and histories to round-off for every option of the law, the same trajectory,
and (through its custom JVP) the same derivatives, batched or not.
"""

from __future__ import annotations

import dataclasses
import itertools
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi import native
from jaxdpi.dem import DEMConfig, DEMParams, PlaneWall, Simulation, make_particles
from jaxdpi.dem.integrate import verlet_step
from jaxdpi.dem.interactions import (
    _pair_forces_native,
    _pair_forces_xla,
    pair_forces,
    wall_forces,
)
from jaxdpi.dem.walls import CylinderWall, DiskWall

pytestmark = pytest.mark.skipif(
    not native.available(), reason="no C++ compiler here: the native kernel cannot be built"
)

R_CARRIER, R_API = 35e-6, 2.5e-6


def carrier_with_api(n_api=60, seed=0, spread=0.3e-6):
    """One carrier at the origin with ``n_api`` API on its surface, overlapping or just
    apart (gaps within +-``spread``), random velocities, spins and weights 1-5."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n_api, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    x = np.vstack(
        [[0.0, 0.0, 0.0], d * (R_CARRIER + R_API - rng.uniform(-spread, spread, (n_api, 1)))]
    )
    radius = np.r_[R_CARRIER, np.full(n_api, R_API)]
    return make_particles(
        x,
        radius,
        species=np.r_[0, np.ones(n_api, int)],
        v=rng.normal(scale=0.3, size=x.shape),
        omega=rng.normal(scale=1e4, size=x.shape),
        weight=np.r_[1.0, rng.integers(1, 6, n_api).astype(float)],
    )


def with_random_histories(pl, rng):
    return eqx.tree_at(
        lambda q: (q.xi, q.roll),
        pl,
        (
            jnp.asarray(rng.normal(scale=1e-8, size=pl.xi.shape)),
            jnp.asarray(rng.normal(scale=1e-3, size=pl.roll.shape)),
        ),
    )


def softened_params():
    """Table 2 with softened cohesion (theta, shift, soft gap), so that both branches of
    the van der Waals law are hit; no gravity."""
    params = DEMParams.create(hamaker=1e-19, gravity=(0, 0, 0))
    return eqx.tree_at(
        lambda q: (q.soft_theta, q.soft_shift, q.soft_gap),
        params,
        (jnp.asarray(0.5), jnp.asarray(2e-10), jnp.asarray(1e-9)),
    )


def law_options(rolling, cap, cohesion, scale_rolling):
    return DEMConfig(
        skin=1e-6,
        rolling_model=rolling,
        tangential_cap=cap,
        cohesion=cohesion,
        scale_rolling=scale_rolling,
    )


def relative_error(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(a))), 1e-300))


@pytest.mark.parametrize(
    "rolling, cap, cohesion, scale_rolling",
    list(itertools.product(("cdt", "epsd2", "none"), ("liggghts", "total"), (True, False), (True,)))
    + [("cdt", "liggghts", True, False), ("epsd2", "total", True, False)],
)
def test_native_pair_kernel_equals_the_jax_law_for_every_option(
    rolling, cap, cohesion, scale_rolling
):
    cfg = law_options(rolling, cap, cohesion, scale_rolling)
    params = softened_params()
    p = carrier_with_api()
    sim = Simulation(p, params, config=cfg, dt=1e-9, overlap_tolerance=10.0)
    state = sim.init_state()
    rng = np.random.default_rng(1)
    for pl in state.pair_lists:
        assert pl.capacity > int(pl.count) > 0  # empty slots are part of the check
        pl = with_random_histories(pl, rng)
        ref = jax.jit(lambda q, pl: _pair_forces_xla(cfg, params, q, pl, 1e-9))(state.particles, pl)
        out = jax.jit(lambda q, pl: _pair_forces_native(cfg, params, q, pl, 1e-9))(
            state.particles, pl
        )
        for name, a, b in zip(("force", "torque", "xi", "roll"), ref, out):
            if float(jnp.max(jnp.abs(a))) == 0.0:
                assert float(jnp.max(jnp.abs(b))) == 0.0, name
                continue
            assert relative_error(a, b) < 1e-13, (pl.name, name, relative_error(a, b))


def spread_out(arrays, n, rng, runs=(3, 40, 1, 17, 33)):
    """The slots of ``arrays`` (index arrays first, then (P,3) histories) with runs of
    empty slots put between them: ``runs`` empties after slot 0, 1, ... in turn, and 50 at
    the end. Empty slots get the sentinel ``n`` and random histories (the kernel must
    ignore them). Returns the new arrays and the new positions of the old slots."""
    p = arrays[0].shape[0]
    gaps = np.array([runs[k % len(runs)] for k in range(p)])
    where = np.arange(p) + np.cumsum(np.r_[0, gaps[:-1]])
    size = int(where[-1]) + 1 + 50
    out = []
    for a in arrays:
        a = np.asarray(a)
        if a.ndim == 1:
            b = np.full(size, n, a.dtype)
        else:
            b = rng.normal(scale=1e-6, size=(size,) + a.shape[1:])
        b[where] = a
        out.append(jnp.asarray(b))
    return out, where


@pytest.mark.parametrize("rolling", ("cdt", "epsd2"))
def test_blocks_of_empty_slots_change_no_output_bit(rolling):
    """The kernels skip blocks of empty slots (pair_kernel.cc, kSkipBlock): a list with
    runs of 1-50 empty slots between its pairs (blocks of 16 wholly empty and partly
    filled) must give the forces and torques of the compact list bit for bit, the same
    histories in the filled slots, and zero histories in the empty ones."""
    cfg = law_options(rolling, "liggghts", True, True)
    params = softened_params()
    rng = np.random.default_rng(3)
    p = carrier_with_api()
    n = p.x.shape[0]
    state = Simulation(p, params, config=cfg, dt=1e-9, overlap_tolerance=10.0).init_state()
    run = jax.jit(lambda q, pl: _pair_forces_native(cfg, params, q, pl, 1e-9))
    for pl in state.pair_lists:
        pl = with_random_histories(pl, rng)
        (i, j, xi, roll), where = spread_out((pl.i, pl.j, pl.xi, pl.roll), n, rng)
        spread = dataclasses.replace(pl, i=i, j=j, xi=xi, roll=roll, capacity=int(i.shape[0]))
        compact, wide = run(state.particles, pl), run(state.particles, spread)
        for a, b in zip(compact[:2], wide[:2]):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        empty = np.ones(spread.capacity, bool)
        empty[where] = False
        for a, b in zip(compact[2:], wide[2:]):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b)[where])
            assert not np.any(np.asarray(b)[empty])

    walls = (DiskWall([0, 0, 0], [0, 0, 1], 0.2e-3, cohesive=True),)
    q = particles_near_walls()
    wsim = Simulation(q, params, walls=walls, config=cfg, dt=1e-9, overlap_tolerance=1e9)
    wl = with_random_histories(wsim.init_state().wall_lists[0], rng)
    (idx, xi, roll), where = spread_out((wl.idx, wl.xi, wl.roll), q.x.shape[0], rng)
    wide_wl = dataclasses.replace(wl, idx=idx, xi=xi, roll=roll, capacity=int(idx.shape[0]))
    wall_run = jax.jit(lambda q, w: wall_forces(params, cfg, q, walls, w, 1e-9))
    compact, wide = wall_run(q, (wl,)), wall_run(q, (wide_wl,))
    assert float(jnp.max(jnp.abs(compact[0]))) > 0.0
    for a, b in zip(compact[:2], wide[:2]):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    empty = np.ones(wide_wl.capacity, bool)
    empty[where] = False
    for name in ("xi", "roll"):
        a, b = np.asarray(getattr(compact[2][0], name)), np.asarray(getattr(wide[2][0], name))
        np.testing.assert_array_equal(a, b[where])
        assert not np.any(b[empty]), name


def particles_near_walls(seed=0, n=120):
    """Carriers and API (weights 1-5) in a tube of radius 0.2 mm closed by a disk at
    z = 0 and with a lid (a plane) at z = 0.8 mm: touching, just apart (gaps within the
    cohesion range) and out of reach of each wall, random velocities and spins."""
    rng = np.random.default_rng(seed)
    species = rng.integers(0, 2, n)
    radius = np.where(species == 0, R_CARRIER, R_API)
    phi = rng.uniform(0, 2 * np.pi, n)
    gap = rng.uniform(-0.2e-6, 0.6e-6, n) * (rng.uniform(size=n) < 0.7)
    which = rng.integers(0, 3, n)  # next to the tube, the disk or the plane
    rho = np.where(which == 0, 0.2e-3 - radius - gap, rng.uniform(0, 0.1e-3, n))
    x = np.stack([rho * np.cos(phi), rho * np.sin(phi), rng.uniform(0.1e-3, 0.5e-3, n)], 1)
    x[which == 1, 2] = (radius + gap)[which == 1]
    x[which == 2, 2] = (0.8e-3 - radius - gap)[which == 2]
    x[:5] = [[0.3e-3, 0.1e-3 * k, -1e-3] for k in range(5)]  # beside the disk, below the
    # tube: infinite distances
    return make_particles(
        x,
        radius,
        species=species,
        v=rng.normal(scale=0.3, size=x.shape),
        omega=rng.normal(scale=1e4, size=x.shape),
        weight=rng.integers(1, 6, n).astype(float),
    )


@pytest.mark.parametrize(
    "rolling, cap, cohesion, scale_rolling",
    list(itertools.product(("cdt", "epsd2", "none"), ("liggghts", "total"), (True,), (True,)))
    + [("cdt", "liggghts", False, True), ("epsd2", "total", True, False)],
)
def test_native_wall_kernel_equals_the_jax_law_for_every_option(
    rolling, cap, cohesion, scale_rolling
):
    cfg = law_options(rolling, cap, cohesion, scale_rolling)
    params = softened_params()
    p = particles_near_walls()
    walls = (
        CylinderWall([0, 0, 0], [0, 0, 1], 0.2e-3, 1e-3, cohesive=cohesion),
        DiskWall([0, 0, 0], [0, 0, 1], 0.2e-3, cohesive=False),
        PlaneWall([0, 0, 0.8e-3], [0, 0, -1], cohesive=cohesion),
    )
    # the particles may overlap each other (pairs are not what is tested here)
    sim = Simulation(p, params, walls=walls, config=cfg, dt=1e-9, overlap_tolerance=1e9)
    state = sim.init_state()
    rng = np.random.default_rng(2)
    wall_lists = tuple(with_random_histories(wl, rng) for wl in state.wall_lists)
    counts = [int(wl.count) for wl in wall_lists]
    assert all(0 < c < wl.capacity for c, wl in zip(counts, wall_lists)), counts  # empty slots
    out = {}
    for kernel in ("xla", "native"):
        c = dataclasses.replace(cfg, pair_kernel=kernel)
        out[kernel] = jax.jit(lambda q, wl, c=c: wall_forces(params, c, q, walls, wl, 1e-9))(
            state.particles, wall_lists
        )
    ref, new = out["xla"], out["native"]
    assert float(jnp.max(jnp.abs(ref[0]))) > 0.0
    for name, a, b in (("force", ref[0], new[0]), ("torque", ref[1], new[1])):
        assert relative_error(a, b) < 1e-13, (name, relative_error(a, b))
    for k, (wa, wb) in enumerate(zip(ref[2], new[2])):
        for name in ("xi", "roll"):
            a, b = getattr(wa, name), getattr(wb, name)
            if float(jnp.max(jnp.abs(a))) == 0.0:
                assert float(jnp.max(jnp.abs(b))) == 0.0, (k, name)
                continue
            assert relative_error(a, b) < 1e-13, (k, name, relative_error(a, b))


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="one core: no second thread to share")
def test_a_list_shared_over_threads_gives_the_outputs_of_one_thread(monkeypatch):
    """Chunks of 16 slots (the pair lists here hold 96-1700 slots, the walls' 360) are
    shared over XLA's thread pool; every output must be the one-thread output bit for
    bit, and the JAX law's to round-off."""
    from jaxdpi.dem import interactions

    cfg = DEMConfig(skin=1e-6)
    params = DEMParams.create(hamaker=1e-19, gravity=(0, 0, 0))
    p = particles_near_walls(seed=5, n=360)
    walls = (
        CylinderWall([0, 0, 0], [0, 0, 1], 0.2e-3, 1e-3, cohesive=True),
        DiskWall([0, 0, 0], [0, 0, 1], 0.2e-3),
        PlaneWall([0, 0, 0.8e-3], [0, 0, -1], cohesive=True),
    )
    sim = Simulation(p, params, walls=walls, config=cfg, dt=1e-9, overlap_tolerance=1e9)
    state = sim.init_state()
    outs = {}
    for kernel, chunk in (("native", 16), ("native", 10**9), ("xla", 16)):
        monkeypatch.setattr(interactions, "NATIVE_CHUNK_SLOTS", chunk)
        c = dataclasses.replace(cfg, pair_kernel=kernel)
        pairs = [
            jax.jit(lambda q, pl, c=c: pair_forces(params, c, q, pl, 1e-9))(state.particles, pl)
            for pl in state.pair_lists
        ]
        walls_out = jax.jit(lambda q, wl, c=c: wall_forces(params, c, q, walls, wl, 1e-9))(
            state.particles, state.wall_lists
        )
        outs[kernel, chunk] = jax.tree_util.tree_leaves((pairs, walls_out))
    assert max(pl.capacity for pl in state.pair_lists) > 64
    for a, b, c in zip(outs["native", 16], outs["native", 10**9], outs["xla", 16]):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        if np.issubdtype(np.asarray(c).dtype, np.floating) and float(jnp.max(jnp.abs(c))) > 0:
            assert relative_error(c, a) < 1e-13


def test_native_and_jax_laws_give_one_trajectory_with_a_wall():
    """300 Verlet steps of the agglomerate falling onto a cohesive wall at 0.5 m/s."""
    p = carrier_with_api(n_api=80, spread=0.05e-6)
    p = eqx.tree_at(lambda q: q.v, p, jnp.broadcast_to(jnp.array([0.0, 0.0, -0.5]), p.v.shape))
    p = eqx.tree_at(lambda q: q.x, p, p.x + jnp.array([0.0, 0.0, R_CARRIER + 0.1e-6]))
    params = DEMParams.create(hamaker=1e-19)
    wall = (PlaneWall([0, 0, 0], [0, 0, 1], cohesive=True),)
    finals = {}
    for kernel in ("xla", "native"):
        cfg = DEMConfig(skin=1e-6, pair_kernel=kernel)
        sim = Simulation(p, params, walls=wall, config=cfg, dt=2e-9, overlap_tolerance=10.0)
        run = jax.jit(
            lambda s, cfg=cfg, sim=sim: jax.lax.fori_loop(
                0, 300, lambda _, q: verlet_step(params, cfg, sim.walls, q, sim.dt), s
            )
        )
        finals[kernel] = run(sim.init_state())
    a, b = finals["xla"].particles, finals["native"].particles
    assert float(jnp.max(a.v[0, 2])) > -0.5  # the carrier hit the wall: forces did act
    assert float(jnp.max(jnp.abs(a.x - b.x))) < 1e-12 * R_CARRIER
    assert relative_error(a.v, b.v) < 1e-10
    assert relative_error(a.omega, b.omega) < 1e-10


def test_native_kernel_derivatives_and_batches_are_the_jax_laws():
    p = carrier_with_api(n_api=40)
    cfg_n = DEMConfig(skin=1e-6, pair_kernel="native")
    cfg_x = dataclasses.replace(cfg_n, pair_kernel="xla")
    params = DEMParams.create(hamaker=1e-19, gravity=(0, 0, 0))
    state = Simulation(p, params, config=cfg_x, dt=1e-9, overlap_tolerance=10.0).init_state()
    pl = state.pair_lists[-1]  # API-API

    def observable(log_a, cfg):
        q = eqx.tree_at(lambda r: r.hamaker, params, jnp.exp(log_a))
        force, torque, _ = pair_forces(q, cfg, state.particles, pl, 1e-9)
        return jnp.sum(force[:, 0] * state.particles.x[:, 1]) + jnp.sum(torque**2)

    x0 = jnp.log(1e-19)
    g_native = jax.grad(observable)(x0, cfg_n)
    g_xla = jax.grad(observable)(x0, cfg_x)
    assert float(g_xla) != 0.0
    assert abs(float(g_native - g_xla)) <= 1e-12 * abs(float(g_xla))
    batch = jnp.log(jnp.array([3e-20, 1e-19, 3e-19]))
    v_native = jax.vmap(lambda a: observable(a, cfg_n))(batch)
    v_xla = jnp.stack([observable(a, cfg_x) for a in batch])
    assert relative_error(v_xla, v_native) < 1e-12


def test_native_wall_kernel_derivatives_and_batches_are_the_jax_laws():
    p = particles_near_walls(seed=3, n=40)
    walls = (PlaneWall([0, 0, 0.8e-3], [0, 0, -1], cohesive=True),)
    params = DEMParams.create(hamaker=1e-19, gravity=(0, 0, 0))
    cfg_n = DEMConfig(skin=1e-6, pair_kernel="native")
    cfg_x = dataclasses.replace(cfg_n, pair_kernel="xla")
    sim = Simulation(p, params, walls=walls, config=cfg_x, dt=1e-9, overlap_tolerance=1e9)
    state = sim.init_state()

    def observable(shift, cfg):  # the plane moved by ``shift`` (m), and A_wall scaled
        q = eqx.tree_at(lambda r: r.hamaker_wall, params, params.hamaker_wall * (1 + 1e5 * shift))
        moved = (eqx.tree_at(lambda w: w.point, walls[0], walls[0].point.at[2].add(shift)),)
        force, torque, _ = wall_forces(q, cfg, state.particles, moved, state.wall_lists, 1e-9)
        return jnp.sum(force[:, 2] * state.particles.weight) + 1e6 * jnp.sum(torque**2)

    g_native = jax.grad(observable)(0.0, cfg_n)
    g_xla = jax.grad(observable)(0.0, cfg_x)
    assert float(g_xla) != 0.0
    assert abs(float(g_native - g_xla)) <= 1e-12 * abs(float(g_xla))
    shifts = jnp.array([-1e-8, 0.0, 2e-8])
    v_native = jax.vmap(lambda a: observable(a, cfg_n))(shifts)
    v_xla = jnp.stack([observable(a, cfg_x) for a in shifts])
    assert relative_error(v_xla, v_native) < 1e-12


def test_a_misspelt_pair_kernel_is_refused_by_name():
    with pytest.raises(ValueError, match="pair_kernel must be one of 'xla', 'native', 'auto'"):
        DEMConfig(pair_kernel="fast")


def test_auto_takes_the_native_kernel_here_unless_the_environment_says_otherwise(monkeypatch):
    from jaxdpi.dem.interactions import resolved_pair_kernel

    monkeypatch.delenv("JAXDPI_PAIR_KERNEL", raising=False)
    assert resolved_pair_kernel(DEMConfig()) == "native"  # a CPU with a compiler
    monkeypatch.setenv("JAXDPI_PAIR_KERNEL", "xla")
    assert resolved_pair_kernel(DEMConfig()) == "xla"
    assert resolved_pair_kernel(DEMConfig(pair_kernel="native")) == "native"  # explicit wins
    monkeypatch.setenv("JAXDPI_PAIR_KERNEL", "quick")
    with pytest.raises(ValueError, match="JAXDPI_PAIR_KERNEL must be one of"):
        resolved_pair_kernel(DEMConfig())
