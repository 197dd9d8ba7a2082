"""Agglomerate construction and formation (paper section 2.4)."""

import numpy as np
import pytest

from jaxdpi.scenarios import agglomerate as ag


def test_api_count_from_mass_fraction():
    # paper: ~130 API of 5 um, ~2000 of 2 um per 70 um carrier at mass fraction 0.045
    n5 = ag.api_count(0.045, 70e-6, 5e-6)
    n2 = ag.api_count(0.045, 70e-6, 2e-6)
    assert abs(n5 - 130) <= 2 and abs(n2 - 2000) <= 40
    # exact: n m_a / (n m_a + m_c) reproduces the fraction
    ratio = (70 / 5) ** 3
    assert n5 / (n5 + ratio) == pytest.approx(0.045, rel=0.01)


def test_bad_coarsening_factor_named():
    for bad in (0, 3, 7, 2.5):
        with pytest.raises(ValueError, match="coarsening factor"):
            ag.AgglomerateSpec(n_api=130, factor=bad)


def test_monolayer_that_cannot_fit_is_an_error():
    cap = ag.monolayer_capacity(35e-6, 2.5e-6)
    assert 500 < cap < 1000
    with pytest.raises(ValueError, match="monolayer"):
        ag.check_monolayer(ag.AgglomerateSpec(n_api=cap + 1))
    ag.check_monolayer(ag.AgglomerateSpec(n_api=130))
    # below the hexagonal bound but beyond random packing: insertion reports it
    with pytest.raises(ValueError, match="random insertion"):
        ag.insert_api(
            np.random.default_rng(0), int(0.9 * cap), 35e-6, 2.5e-6, (2e-9, 2e-8), max_tries=20_000
        )


def test_insertion_is_seeded_non_overlapping_and_in_the_shell():
    a = ag.insert_api(np.random.default_rng(3), 130, 35e-6, 2.5e-6, (2e-9, 20e-9))
    b = ag.insert_api(np.random.default_rng(3), 130, 35e-6, 2.5e-6, (2e-9, 20e-9))
    c = ag.insert_api(np.random.default_rng(4), 130, 35e-6, 2.5e-6, (2e-9, 20e-9))
    assert np.array_equal(a, b) and not np.allclose(a, c)
    gap = np.linalg.norm(a, axis=1) - 37.5e-6
    assert gap.min() >= 2e-9 - 1e-15 and gap.max() <= 20e-9 + 1e-15
    d = np.linalg.norm(a[:, None] - a[None], axis=-1) + np.eye(130)
    assert d.min() >= 5e-6
    # uniform directions: the mean direction is near zero
    assert np.linalg.norm((a / np.linalg.norm(a, axis=1, keepdims=True)).mean(0)) < 0.25


def test_parcel_and_representative_layouts():
    rep = ag.AgglomerateSpec(factor=10)
    par = ag.AgglomerateSpec(factor=10, method="parcel")
    assert rep.n_sim == par.n_sim == 13
    assert rep.weight == 10 and par.weight == 1
    assert par.sim_api_radius == pytest.approx(2.5e-6 * 10 ** (1 / 3))
    assert rep.primaries().sum() == par.primaries().sum() == 131


def test_formation_attaches_every_api_and_is_deterministic():
    spec = ag.AgglomerateSpec(factor=13)  # 10 API: small and quick (same as test_impact)
    f1 = ag.form_agglomerates(spec, [0, 1, 2])
    assert np.all(f1.stats["attached"] == 1.0)
    assert np.all(f1.stats["api_carrier_contacts"] + f1.stats["api_api_contacts"] >= spec.n_sim)
    assert np.all(f1.stats["mean_overlap"] > 0)
    dist = np.linalg.norm(f1.api_positions, axis=-1) - spec.carrier_radius - spec.sim_api_radius
    assert np.all(dist < 0)  # every API overlaps the carrier slightly (no API-API stacks here)
    f2 = ag.form_agglomerates(spec, [0, 1, 2])
    assert np.array_equal(f2.api_positions, f1.api_positions)  # same seeds, bit for bit
    f3 = ag.form_agglomerates(spec, [2, 1, 0])  # the batch order changes only round-off
    np.testing.assert_allclose(f3.api_positions[::-1], f1.api_positions, rtol=0, atol=1e-10)
    assert not np.allclose(f1.api_positions[0], f1.api_positions[1])


def test_formation_that_cannot_land_raises():
    spec = ag.AgglomerateSpec(factor=13)
    with pytest.raises(RuntimeError, match="loose"):
        ag.form_agglomerates(
            spec, [0, 1, 2], insert_gap=(0.4e-6, 0.5e-6), max_landing_time=4e-6, check_every=500
        )


def test_positions_file_round_trip(tmp_path):
    spec = ag.AgglomerateSpec(factor=13)
    api = ag.insert_api(
        np.random.default_rng(1), spec.n_sim, spec.carrier_radius, spec.sim_api_radius, (0.0, 0.0)
    )
    centre = np.array([1e-3, 2e-3, 3e-3])
    x = np.vstack([centre, api * (1 - 1e-9) + centre])
    species = np.r_[0, np.ones(spec.n_sim, int)]
    ag.write_xyz(tmp_path / "a.xyz", x, species)
    carriers, apis = ag.read_positions(tmp_path / "a.xyz")
    np.testing.assert_allclose(carriers[0], centre, rtol=1e-11)
    formed = ag.agglomerate_from_positions(spec, apis, carriers[0])
    np.testing.assert_allclose(formed.api_positions[0], api * (1 - 1e-9), atol=1e-15)
    assert formed.stats["attached"][0] == 1.0
    # plain text in micrometres, 4 columns
    np.savetxt(tmp_path / "a.txt", np.c_[x * 1e6, species], header="x y z species (um)")
    c2, a2 = ag.read_positions(tmp_path / "a.txt", units="um")
    np.testing.assert_allclose(a2, apis, rtol=1e-9)
    with pytest.raises(ValueError, match="api_positions"):
        ag.agglomerate_from_positions(spec, apis[:-1], carriers[0])
