"""Representative-particle rules (PHYSICS.md section 4) as equivalence tests, and
momentum conservation with weighted API."""

import numpy as np
import pytest

from jaxdpi.coarse import (
    check_coarsening_factor,
    parcel_radius,
    parcel_system,
    representative_subset,
)
from jaxdpi.dem import DEMConfig, Simulation, make_particles

from dem_cases import R_API, R_CARRIER, no_gravity_params


def _carrier_with_api(n_copies, weight, interactions=((0, 0), (0, 1))):
    """A moving carrier and an API just off its surface; the API is either n_copies
    primaries at one position or one particle of the given weight. API-API
    interactions are off: primaries at one position stand for one representative."""
    api_pos = [R_CARRIER + R_API + 0.3e-6, 0.2e-6, 0.0]
    x = np.array([[0.0, 0.0, 0.0]] + [api_pos] * n_copies)
    v = np.zeros_like(x)
    v[0] = [0.3, 0.05, 0.0]  # the carrier runs into the API obliquely
    species = [0] + [1] * n_copies
    radius = [R_CARRIER] + [R_API] * n_copies
    w = [1.0] + [float(weight)] * n_copies
    p = make_particles(x, radius, species=species, weight=w, v=v)
    params = no_gravity_params(hamaker=1e-19)
    # Overlap tolerance check is on the listed pairs only; API-API is not listed.
    sim = Simulation(p, params, config=DEMConfig(skin=2e-6, interactions=interactions), dt=2e-9)
    return sim, sim.init_state()


def test_primaries_at_one_position_equal_one_representative():
    n = 13
    sim_p, st_p = _carrier_with_api(n, 1.0)
    sim_r, st_r = _carrier_with_api(1, float(n))
    st_p = sim_p.run(st_p, 3000)
    st_r = sim_r.run(st_r, 3000)
    xp, xr = np.asarray(st_p.particles.x), np.asarray(st_r.particles.x)
    vp, vr = np.asarray(st_p.particles.v), np.asarray(st_r.particles.v)
    wp, wr = np.asarray(st_p.particles.omega), np.asarray(st_r.particles.omega)
    # The carrier actually interacted (it was deflected and spun up).
    assert abs(vr[0, 1] - 0.05) > 1e-4
    assert np.linalg.norm(wr[0]) > 1.0
    np.testing.assert_allclose(xp[0], xr[0], rtol=0, atol=1e-16)
    np.testing.assert_allclose(vp[0], vr[0], rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(wp[0], wr[0], rtol=1e-11, atol=1e-8)
    for k in range(1, n + 1):  # every primary moves like the representative
        np.testing.assert_allclose(xp[k], xr[1], rtol=0, atol=1e-16)
        np.testing.assert_allclose(vp[k], vr[1], rtol=1e-11, atol=1e-14)


def test_momentum_conserved_with_weighted_api():
    rng = np.random.default_rng(3)
    carriers = np.array([[0.0, 0.0, 0.0], [2 * R_CARRIER + 3 * R_API, 0.0, 0.0]])
    x = list(carriers)
    while len(x) < 14:  # API near the carrier surfaces, overlapping nothing
        c = carriers[len(x) % 2]
        d = rng.normal(size=3)
        cand = c + (R_CARRIER + R_API + 1e-7) * d / np.linalg.norm(d)
        gaps = [
            np.linalg.norm(cand - q) - R_API - (R_CARRIER if k < 2 else R_API)
            for k, q in enumerate(x)
        ]
        if min(gaps) > 0:
            x.append(cand)
    x = np.array(x)
    v = rng.normal(scale=0.2, size=x.shape)
    weights = [1, 1] + list(rng.choice([1, 5, 13, 26], size=12))
    p = make_particles(
        x, [R_CARRIER] * 2 + [R_API] * 12, species=[0] * 2 + [1] * 12, weight=weights, v=v
    )
    sim = Simulation(p, no_gravity_params(hamaker=1e-19), config=DEMConfig(skin=2e-6), dt=2e-9)
    st = sim.init_state()
    p0 = np.asarray(st.particles.momentum())
    st = sim.run(st, 4000)
    p1 = np.asarray(st.particles.momentum())
    scale = float(np.sum(np.asarray(p.total_mass)[:, None] * np.abs(v)))
    assert np.linalg.norm(st.force) > 0  # contacts and cohesion were active
    assert np.max(np.abs(p1 - p0)) / scale < 1e-12


def test_representative_subset_and_factor_checks():
    pos = np.arange(130 * 3, dtype=float).reshape(130, 3)
    sub, w = representative_subset(pos, 10)
    assert sub.shape == (13, 3) and np.all(w == 10)
    sub, w = representative_subset(pos, 26, rng=np.random.default_rng(0))
    assert sub.shape == (5, 3) and np.all(w == 26)
    with pytest.raises(ValueError, match="does not divide the API count 130"):
        check_coarsening_factor(130, 3)
    with pytest.raises(ValueError, match=">= 1"):
        check_coarsening_factor(130, 0)


def test_parcel_sizes_follow_paper():
    # 3 carriers of 70 um -> one 101 um parcel; API parcels of 3 primaries of 5 um -> 7.2 um.
    assert 2 * parcel_radius(35e-6, 3) == pytest.approx(101e-6, rel=0.005)
    assert 2 * parcel_radius(2.5e-6, 3) == pytest.approx(7.2e-6, rel=0.005)
    radii, info = parcel_system([35e-6, 2.5e-6], [0, 1], {0: 3, 1: 3})
    np.testing.assert_allclose(radii, [35e-6 * 3 ** (1 / 3), 2.5e-6 * 3 ** (1 / 3)])
    np.testing.assert_allclose(info.primaries_per_parcel, [3, 3])
    # A parcel of the same density carries exactly the mass of its primaries.
    assert (radii[0] / 35e-6) ** 3 == pytest.approx(3.0)


def test_parcel_particles_carry_the_mass_of_their_primaries():
    from jaxdpi.coarse import make_parcel_particles
    from jaxdpi.dem.particles import make_particles

    x = np.array([[0.0, 0, 0], [1e-4, 0, 0]])
    parcels, info = make_parcel_particles(x, [35e-6, 2.5e-6], 1520.0, [0, 1], {0: 3, 1: 387 // 129})
    primaries = make_particles(x, [35e-6, 2.5e-6], 1520.0, species=[0, 1])
    np.testing.assert_allclose(
        np.asarray(parcels.total_mass), 3 * np.asarray(primaries.total_mass), rtol=1e-12
    )
    np.testing.assert_allclose(np.asarray(parcels.weight), 1.0)
    np.testing.assert_allclose(info.primary_radius, [35e-6, 2.5e-6])
