"""Lists grown after an in-jit overflow (``runner.dem.grown_after_overflow``): the
inhaler's coupled chunk is redone from its start with lists sized from what its builds
counted, and the padding changes no force. Lists cut back to their need
(``runner.dem.shrunk_to_need``) keep their contents and the trajectory."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi.dem import DEMConfig, Simulation, make_particles
from jaxdpi.dem.params import DEMParams
from jaxdpi.dem.walls import PlaneWall
from jaxdpi.runner.dem import grown_after_overflow, list_sizes


def _icosahedron():
    """(12, 3) unit vectors to the vertices of an icosahedron."""
    phi = (1 + 5**0.5) / 2
    ico = np.array(
        [[0, s1, s2 * phi] for s1 in (-1, 1) for s2 in (-1, 1)]
        + [[s1, s2 * phi, 0] for s1 in (-1, 1) for s2 in (-1, 1)]
        + [[s2 * phi, 0, s1] for s1 in (-1, 1) for s2 in (-1, 1)],
        dtype=float,
    )
    return ico / np.linalg.norm(ico, axis=1, keepdims=True)


def _state():
    """A carrier above a wall with 12 API 5 nm off its surface at the icosahedron's
    vertices, and two API 5 nm apart (listed pairs, none overlapping)."""
    ico = _icosahedron()
    centre = np.array([0.0, 0.0, 60e-6])
    pair = [[100e-6, 0, 60e-6], [100e-6 + 5e-6 + 5e-9, 0, 60e-6]]  # a listed API-API pair
    x = np.vstack([centre, centre + (37.5e-6 + 5e-9) * ico, pair])
    p = make_particles(
        x, [35e-6] + [2.5e-6] * 14, density=1520.0, species=[0] + [1] * 14, v=np.zeros((15, 3))
    )
    sim = Simulation(
        p,
        DEMParams.create(gravity=(0, 0, 0)),
        walls=(PlaneWall([0, 0, 0], [0, 0, 1]),),
        config=DEMConfig(),
        dt=2e-9,
    )
    return sim, sim.init_state()


def _with_counts(state, pair_counts, wall_counts, occupancy=None):
    """``state`` as a stretch that overflowed would leave it: counts past the lists."""
    lists = tuple(
        eqx.tree_at(lambda q: q.count, pl, jnp.asarray(c, jnp.int32))
        for pl, c in zip(state.pair_lists, pair_counts)
    )
    if occupancy is not None:
        lists = tuple(
            eqx.tree_at(lambda q: q.max_occupancy, pl, jnp.asarray(o, jnp.int32))
            for pl, o in zip(lists, occupancy)
        )
    walls = tuple(
        eqx.tree_at(lambda q: q.count, wl, jnp.asarray(c, jnp.int32))
        for wl, c in zip(state.wall_lists, wall_counts)
    )
    return eqx.tree_at(
        lambda s: (s.pair_lists, s.wall_lists, s.overflow), state, (lists, walls, jnp.asarray(True))
    )


def test_lists_grow_to_one_and_a_half_times_the_counted_need_and_keep_their_contents():
    sim, before = _state()
    sizes = list_sizes(before)
    api_api = sizes["pair_lists"][1][0]
    after = _with_counts(before, [0, api_api + 10], [0])
    grown = grown_after_overflow(before, after)
    new = list_sizes(grown)
    assert new["pair_lists"][1][0] == int(np.ceil(1.5 * (api_api + 10)))
    assert new["pair_lists"][0] == sizes["pair_lists"][0]  # its last build fitted
    assert new["wall_lists"] == sizes["wall_lists"]
    assert not bool(grown.overflow)
    old, big = before.pair_lists[1], grown.pair_lists[1]
    assert int(old.count) == 1  # a real pair, carried into the larger list
    np.testing.assert_array_equal(np.asarray(big.i[:api_api]), np.asarray(old.i))
    assert np.all(np.asarray(big.i[api_api:]) == 15)  # padding: the empty-slot sentinel
    # contents and histories kept, padding adds nothing: forces equal to the last bit
    ref = sim._refresh(sim.params, sim.config, sim.walls, before, sim.dt)
    got = sim._refresh(sim.params, sim.config, sim.walls, grown, sim.dt)
    assert np.abs(np.asarray(ref.force)).max() > 0
    np.testing.assert_array_equal(np.asarray(got.force), np.asarray(ref.force))
    np.testing.assert_array_equal(np.asarray(got.torque), np.asarray(ref.torque))


def test_no_list_shrinks_or_grows_past_every_possible_partner():
    _, before = _state()
    sizes = list_sizes(before)
    after = _with_counts(
        before, [sizes["pair_lists"][0][0] + 100, 0], [sizes["wall_lists"][0] + 100]
    )
    new = list_sizes(grown_after_overflow(before, after))
    # carrier-API: 14 possible pairs, fewer than the list already holds; wall: 15 particles
    assert new["pair_lists"][0][0] == max(sizes["pair_lists"][0][0], 14)
    assert new["wall_lists"] == [max(sizes["wall_lists"][0], 15)]


def test_an_overflow_the_last_build_does_not_show_doubles_every_list():
    _, before = _state()
    sizes = list_sizes(before)
    grown = grown_after_overflow(before, _with_counts(before, [0, 0], [0]))
    new = list_sizes(grown)
    for (c0, p0), (c1, p1), pl in zip(sizes["pair_lists"], new["pair_lists"], before.pair_lists):
        most = pl.query.shape[0] * pl.target.shape[0]
        assert c1 == max(c0, min(2 * c0, most // 2 + 1 if pl.half else most))
        assert p1 == (2 * p0 if pl.method == "cell" else p0)
    assert new["wall_lists"] == [max(c, min(2 * c, 15)) for c in sizes["wall_lists"]]


def test_a_build_that_fits_after_an_overflow_keeps_the_peak_need_for_the_host():
    """In a compiled loop an API comes close to the listed pair (the one-slot API-API list
    overflows) and moves away again (the next build fits): the list still reports the
    larger need, so the host grows that list to 1.5 x it instead of doubling every list."""
    from jaxdpi.dem.integrate import rebuild_lists
    from jaxdpi.dem.neighbors import overflowed
    from jaxdpi.runner.dem import with_list_sizes

    sim, st = _state()
    sizes = list_sizes(st)
    sizes["pair_lists"][1][0] = 1  # room for the one API-API pair only

    tight = with_list_sizes(st, sizes)
    x0 = np.asarray(tight.particles.x)
    near = x0.copy()
    near[1] = [100e-6, 5e-6 + 5e-9, 60e-6]  # API 1 beside the pair's first API
    rebuild = eqx.filter_jit(rebuild_lists)

    def at(state, x):
        return eqx.tree_at(lambda q: q.particles.x, state, jnp.asarray(x))

    crowded = rebuild(sim.walls, at(tight, near))
    assert bool(crowded.overflow) and int(crowded.pair_lists[1].count) >= 2
    need = int(crowded.pair_lists[1].count)
    apart = rebuild(sim.walls, at(crowded, x0))
    alone = rebuild(sim.walls, at(tight, x0))  # the same build without the overflow before
    assert int(alone.pair_lists[1].count) == 1 and not bool(overflowed(alone.pair_lists[1]))
    assert int(apart.pair_lists[1].count) == need and bool(overflowed(apart.pair_lists[1]))
    assert int(apart.pair_lists[0].count) == int(alone.pair_lists[0].count)
    new = list_sizes(grown_after_overflow(tight, apart))
    assert new["pair_lists"][1][0] == int(np.ceil(1.5 * need))
    assert new["pair_lists"][0] == sizes["pair_lists"][0]
    assert new["wall_lists"] == sizes["wall_lists"]


def test_growth_factor_must_exceed_one():
    _, before = _state()
    with pytest.raises(ValueError, match="growth must be > 1"):
        grown_after_overflow(before, before, growth=1.0)


def _impacting(skin, method="auto"):
    """The carrier of :func:`_state` with its 12 API, 1.5 µm above the wall and falling at
    5 m/s, under cohesion: the API are pulled onto the carrier, the carrier hits the wall
    (after ~150 steps) and bounces, and every list is rebuilt many times on the way
    (every ~25 steps at skin 0.5 µm, ~250 at 5 µm)."""
    centre = np.array([0.0, 0.0, 36.5e-6])
    x = np.vstack([centre, centre + (37.5e-6 + 5e-9) * _icosahedron()])
    q = make_particles(
        x,
        [35e-6] + [2.5e-6] * 12,
        density=1520.0,
        species=[0] + [1] * 12,
        v=np.tile([0.0, 0.0, -5.0], (13, 1)),
    )
    s = Simulation(
        q,
        DEMParams.create(gravity=(0, 0, 0)),
        walls=(PlaneWall([0, 0, 0], [0, 0, 1]),),
        config=DEMConfig(skin=skin, neighbor_method=method),
        dt=2e-9,
    )
    return s, s.init_state()


def test_the_skin_changes_only_when_lists_are_rebuilt_not_the_trajectory():
    """The inhaler's 5 µm skin (``[coupling] dem_skin``) against the 0.5 µm default: the
    same cohesive impact with in-loop rebuilds (``integrate.rollout``) gives the same
    positions and velocities to round-off. Independent reference: the thin-skin run,
    whose lists hold fewer empty slots but the same contacts. (The pairs keep their
    order in the lists, so the sums run in the same order and agree bit for bit.)"""
    from jaxdpi.dem.integrate import rollout

    finals = {}
    for skin in (0.5e-6, 5e-6):
        sim, state = _impacting(skin)
        out = rollout(sim.params, sim.config, sim.walls, state, 600, sim.dt)
        assert not bool(out.overflow)
        finals[skin] = out
    thin, thick = finals[0.5e-6], finals[5e-6]
    # The carrier reached the wall and bounced: the case tests contacts, not free flight.
    assert float(thin.particles.v[0, 2]) > 0.0
    for name in ("x", "v", "omega"):
        np.testing.assert_array_equal(getattr(thick.particles, name), getattr(thin.particles, name))
    np.testing.assert_array_equal(thick.force, thin.force)
    assert thin.step == thick.step == 600


def test_lists_cut_to_their_need_keep_contents_and_trajectory():
    """``shrunk_to_need`` (the inhaler cuts lists sized for its pile once the dose flies):
    lists blown up 40x (per-cell slots 8x) run 300 steps with in-loop rebuilds, are cut,
    and run 300 more: positions, velocities, spins and forces equal, bit for bit, those
    of the same second stretch with the lists never cut (independent reference; each
    ``rollout`` call starts by recomputing forces, so both sides split at the same step). The cut lists are smaller than the blown-up ones and hold every
    pair they held before."""
    from jaxdpi.dem.integrate import rollout
    from jaxdpi.runner.dem import shrunk_to_need, with_list_sizes

    sim, state = _impacting(0.5e-6, "cell")
    assert any(pl.method == "cell" for pl in state.pair_lists)
    sizes = list_sizes(state)
    big = {
        "pair_lists": [[40 * c, 8 * p] for c, p in sizes["pair_lists"]],
        "wall_lists": [40 * c for c in sizes["wall_lists"]],
    }
    half = rollout(
        sim.params, sim.config, sim.walls, with_list_sizes(state, big), 300, sim.dt
    )
    assert not bool(half.overflow)
    # Reference: the blown-up lists never cut (padding alone changes nothing, bit for
    # bit: only the order of the listed pairs enters the sums, and it is kept).
    reference = rollout(sim.params, sim.config, sim.walls, half, 300, sim.dt)
    n = half.particles.x.shape[0]
    held = [int(np.sum(np.asarray(pl.i) < n)) for pl in half.pair_lists]
    cut, changed = shrunk_to_need(half, sim.walls, min_saving=0)
    assert changed
    after = list_sizes(cut)
    for (c_big, p_big), (c, p), pl, h in zip(
        big["pair_lists"], after["pair_lists"], cut.pair_lists, held
    ):
        assert c < c_big and c >= h
        assert int(np.sum(np.asarray(pl.i) < n)) == h  # nothing dropped
        if pl.method == "cell":
            assert p < p_big
    out = rollout(sim.params, sim.config, sim.walls, cut, 300, sim.dt)
    assert not bool(out.overflow)
    assert float(reference.particles.v[0, 2]) > 0.0  # the carrier bounced: contacts happened
    for name in ("x", "v", "omega"):
        np.testing.assert_array_equal(getattr(out.particles, name), getattr(reference.particles, name))
    np.testing.assert_array_equal(out.force, reference.force)


def test_lists_are_not_cut_for_a_small_saving():
    """Each cut recompiles the caller: below ``min_saving`` slots nothing changes (the
    same object comes back), and bad factors are refused by name."""
    from jaxdpi.runner.dem import shrunk_to_need, with_list_sizes

    sim, state = _impacting(0.5e-6, "cell")
    sizes = list_sizes(state)
    big = with_list_sizes(
        state,
        {
            "pair_lists": [[8 * c, p] for c, p in sizes["pair_lists"]],
            "wall_lists": list(sizes["wall_lists"]),
        },
    )
    same, changed = shrunk_to_need(big, sim.walls, min_saving=10**9)
    assert not changed and same is big
    cut, changed = shrunk_to_need(big, sim.walls, min_saving=0)
    assert changed
    # small lists are left alone and none is cut below the floor (32 slots by default)
    before, after = list_sizes(big), list_sizes(cut)
    for (c0, _), (c1, _) in zip(before["pair_lists"], after["pair_lists"]):
        assert c1 == c0 or c1 >= 32
    for c0, c1 in zip(before["wall_lists"], after["wall_lists"]):
        assert c1 == c0 or c1 >= 32
    with pytest.raises(ValueError, match="slack"):
        shrunk_to_need(big, sim.walls, slack=1.5, headroom=2.0)


def test_regrowth_blocks_divide_the_stretch_or_take_it_whole():
    from jaxdpi.runner.dem import regrowth_block

    assert regrowth_block(300) == 30  # the inhaler's 1-ms output at the default gas step
    assert regrowth_block(12) == 2
    assert regrowth_block(1) == 1
    assert regrowth_block(631) == 631  # prime: 1-step blocks would cost more than a redo
    assert regrowth_block(96, pieces=10) == 8  # 10 does not divide 96: the next divisor down
    with pytest.raises(ValueError, match="n_steps"):
        regrowth_block(0)


def test_an_overflowing_block_is_redone_with_grown_lists_and_the_trajectory_kept():
    """``advance_regrowing`` (the inhaler's chunk driver): the cohesive impact run in
    blocks of 100 steps from a wall list of one slot, which overflows once the carrier
    and its lower API come near the wall, ends bit for bit where the same blocks end from
    the default lists, which never overflow (independent reference; both split at the
    same steps, since each ``rollout`` call starts by recomputing forces). The redo is
    reported once, with the grown list."""
    from jaxdpi.dem.integrate import rollout
    from jaxdpi.runner.dem import advance_regrowing, with_list_sizes

    sim, state = _impacting(0.5e-6, "cell")
    sizes = list_sizes(state)
    small = with_list_sizes(state, {**sizes, "wall_lists": [1]})
    # compiled once per list shape (``m`` is static)
    advance = eqx.filter_jit(lambda s, m: rollout(sim.params, sim.config, sim.walls, s, m, sim.dt))
    grown = []
    out = advance_regrowing(advance, small, 600, 100, lambda s: s, lambda s, d: d, grown.append)
    assert len(grown) == 1 and list_sizes(out) == list_sizes(grown[0])
    assert list_sizes(out)["wall_lists"][0] > 1
    roomy = with_list_sizes(state, list_sizes(out))  # same shapes: no third compilation
    reference = advance_regrowing(advance, roomy, 600, 100, lambda s: s, lambda s, d: d, grown.append)
    assert len(grown) == 1  # the reference never overflowed
    assert not bool(out.overflow) and out.step == reference.step == 600
    assert float(reference.particles.v[0, 2]) > 0.0  # the carrier bounced off the wall
    for name in ("x", "v", "omega"):
        np.testing.assert_array_equal(getattr(out.particles, name), getattr(reference.particles, name))
    np.testing.assert_array_equal(out.force, reference.force)
    with pytest.raises(ValueError, match="block"):
        advance_regrowing(advance, state, 10, 0, lambda s: s, lambda s, d: d)
