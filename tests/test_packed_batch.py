"""Batches stepped as one packed system (jaxdpi.dem.packed) against vmap over members.

Reference: the vmapped batch, whose members equal their own single runs
(tests/test_transforms.py). The same batches also run packed in two parts on two host
threads (:mod:`jaxdpi.dem.threads`), which rebuild apart: round-off again. Packing only relabels the members' lists, so the first
step's forces agree to round-off and trajectories to round-off amplified by the
contact dynamics; list growth at a rebuild drops no contact in either layout.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi.dem import DEMConfig, PlaneWall, Simulation, broadcast_params, make_particles, threads
from jaxdpi.dem.packed import shared_params

from dem_cases import R_API, R_CARRIER, no_gravity_params


def carriers_falling_on_a_wall(speeds, n_api=24, seed=0):
    """One carrier per speed with ``n_api`` API on its surface (touching or within a few
    nm), falling at ``speed`` (m/s) onto a cohesive plane 50 nm below it."""
    rng = np.random.default_rng(seed)
    members = []
    for speed in speeds:
        # upper hemisphere, evenly spread (Fibonacci), turned at random about z
        z = (np.arange(n_api) + 0.5) / n_api
        phi = np.arange(n_api) * np.pi * (3 - np.sqrt(5)) + rng.uniform(0, 2 * np.pi)
        rho = np.sqrt(1 - z**2)
        d = np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)
        gaps = rng.uniform(-0.5e-9, 3e-9, (n_api, 1))
        x = np.vstack([[0.0, 0.0, 0.0], d * (R_CARRIER + R_API + gaps)])
        x[:, 2] += R_CARRIER + 50e-9
        v = np.zeros_like(x)
        v[:, 2] = -speed
        members.append(
            make_particles(x, [R_CARRIER] + [R_API] * n_api, species=[0] + [1] * n_api, v=v)
        )
    return members


def wall_sim(member, skin=20e-9, margin=1.5):
    params = no_gravity_params(hamaker=1e-19, hamaker_wall=1e-19)
    walls = (PlaneWall([0, 0, 0], [0, 0, 1], cohesive=True),)
    cfg = DEMConfig(skin=skin, capacity_margin=margin)
    return Simulation(member, params, walls=walls, config=cfg, dt=2e-9, overlap_tolerance=1.0)


def run_both_layouts(sim, members, n_steps, threaded=False):
    """The batch vmapped and packed in one part; with ``threaded`` also packed in two
    parts on two host threads (``"threads"``, :mod:`jaxdpi.dem.threads`)."""
    batch = broadcast_params(sim.params, len(members))
    states = sim.init_batch(members, batch)
    out, rebuilds = {}, {}
    runs = [("vmap", 1), ("packed", 1)] + ([("threads", 2)] if threaded else [])
    for name, parts in runs:
        sim.batch_layout = "packed" if name == "threads" else name
        sim.batch_threads, sim.rebuild_count = parts, 0
        out[name] = sim.run_batch(states, n_steps, batch, chunk_steps=100)
        rebuilds[name] = sim.rebuild_count
    sim.batch_threads = "auto"
    return states, out, rebuilds


def test_packed_and_vmapped_batches_give_one_trajectory_through_rebuilds():
    members = carriers_falling_on_a_wall([0.3, 0.6, 1.0])
    sim = wall_sim(members[0])
    states, out, rebuilds = run_both_layouts(sim, members, 1)
    f_v, f_p = np.asarray(out["vmap"].force), np.asarray(out["packed"].force)
    assert np.max(np.abs(f_v)) > 0
    assert np.max(np.abs(f_v - f_p)) <= 1e-12 * np.max(np.abs(f_v))  # step 1: round-off
    states, out, rebuilds = run_both_layouts(sim, members, 150, threaded=True)
    parts = threads.split(states, broadcast_params(sim.params, 3), 2)
    assert [n for _, _, n in parts] == [2, 1]  # the second part: member 2 and a copy of it
    assert {int(np.asarray(p.step).shape[0]) for p, _, _ in parts} == {2}  # one shape
    assert rebuilds["packed"] == rebuilds["vmap"] > 2  # the lists were rebuilt in the run
    a, b = out["vmap"].particles, out["packed"].particles
    assert float(jnp.max(a.v[:, 0, 2])) > -0.3  # the carriers hit the wall: forces acted
    assert float(jnp.max(jnp.abs(a.x - b.x))) < 1e-12 * R_CARRIER
    scale = float(jnp.max(jnp.abs(a.v)))
    assert float(jnp.max(jnp.abs(a.v - b.v))) < 1e-9 * scale
    # two parts (2 members + 1 padded with a copy) on two threads, rebuilding apart
    c = out["threads"].particles
    assert c.x.shape == b.x.shape and np.asarray(out["threads"].step).tolist() == [150] * 3
    assert float(jnp.max(jnp.abs(c.x - b.x))) < 1e-12 * R_CARRIER
    assert float(jnp.max(jnp.abs(c.v - b.v))) < 1e-9 * scale
    for la, lb in zip(out["vmap"].pair_lists, out["packed"].pair_lists):
        np.testing.assert_array_equal(np.asarray(la.i), np.asarray(lb.i))  # member slots
        assert float(jnp.max(jnp.abs(la.xi - lb.xi))) <= 1e-9 * max(
            float(jnp.max(jnp.abs(la.xi))), 1e-30
        )
    assert np.asarray(out["packed"].step).tolist() == [150] * 3


def test_a_list_that_overflows_in_a_packed_run_grows_and_loses_no_contact():
    """Member 1's API converge on its carrier from a loose shell: the carrier-API list,
    sized for the loose start, overflows at a rebuild and must grow; the run then
    equals the vmapped one (which grows the same way)."""
    members = carriers_falling_on_a_wall([0.2, 0.2], n_api=60, seed=1)
    for k in (0, 1):  # both start as a loose shell, only member 1's API move inwards
        centre = members[k].x[0]
        out_dir = (members[k].x[1:] - centre) / jnp.linalg.norm(
            members[k].x[1:] - centre, axis=1, keepdims=True
        )
        # 2.6 um from the carrier's surface: beyond the lists' reach R* + skin = 2.38 um
        loose = centre + out_dir * (R_CARRIER + R_API + 2.6e-6)
        inward = -3.0 * out_dir * k  # m/s: within reach after ~100 steps
        members[k] = eqx.tree_at(
            lambda p: (p.x, p.v),
            members[k],
            (members[k].x.at[1:].set(loose), members[k].v.at[1:].add(inward)),
        )
    sim = wall_sim(members[0], skin=50e-9, margin=1.0)
    states = sim.init_batch(members, broadcast_params(sim.params, 2))
    assert np.asarray(states.pair_lists[0].count).tolist() == [0, 0]
    start_capacity = states.pair_lists[0].capacity
    out, regrow = {}, {}
    # "threads": packed, one member per part on two host threads: only member 1's part
    # grows its list, and the parts are joined at the larger size (jaxdpi.dem.threads)
    for name, layout, parts in (("vmap", "vmap", 1), ("packed", "packed", 1), ("threads", "packed", 2)):
        sim.batch_layout, sim.batch_threads, sim.regrow_count = layout, parts, 0
        out[name] = sim.run_batch(states, 300, broadcast_params(sim.params, 2), chunk_steps=100)
        regrow[name] = sim.regrow_count
    assert regrow["packed"] == regrow["vmap"] >= 1
    after = np.asarray(out["packed"].pair_lists[0].count).tolist()
    assert after[0] == 0 and after[1] == 60 > start_capacity  # member 1 gathered its API
    a, b = out["vmap"].particles, out["packed"].particles
    assert float(jnp.max(jnp.abs(a.x - b.x))) < 1e-12 * R_CARRIER
    assert not bool(np.any(np.asarray(out["packed"].overflow)))
    joined = out["threads"].pair_lists[0]
    assert joined.capacity == out["packed"].pair_lists[0].capacity > start_capacity
    assert np.asarray(joined.count).tolist() == [0, 60]
    assert not bool(np.any(np.asarray(out["threads"].overflow)))
    c = out["threads"].particles
    assert float(jnp.max(jnp.abs(c.x - b.x))) < 1e-12 * R_CARRIER


def test_packing_needs_one_parameter_set(monkeypatch):
    members = carriers_falling_on_a_wall([0.3, 0.6], n_api=6)
    sim = wall_sim(members[0])
    same = broadcast_params(sim.params, 2)
    assert shared_params(same) is not None
    differ = broadcast_params(sim.params, 2, hamaker=jnp.array([1e-19, 2e-19]))
    assert shared_params(differ) is None
    states = sim.init_batch(members, differ)
    sim.batch_layout = "packed"
    with pytest.raises(ValueError, match="batch_layout='packed' needs one parameter set"):
        sim.run_batch(states, 5, differ)
    sim.batch_layout = "auto"  # differing members: vmap, and it runs
    assert np.asarray(sim.run_batch(states, 5, differ).step).tolist() == [5, 5]
    with pytest.raises(ValueError, match="batch_layout must be one of 'auto', 'packed', 'vmap'"):
        Simulation(members[0], sim.params, batch_layout="pack")
    monkeypatch.setenv("JAXDPI_BATCH_LAYOUT", "packd")
    with pytest.raises(ValueError, match="JAXDPI_BATCH_LAYOUT must be one of"):
        sim.run_batch(states, 5, same)
