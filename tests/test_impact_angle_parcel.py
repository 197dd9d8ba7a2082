"""Microscale impacts at 45 deg and with Discrete Parcel Method parcels (README claims).

The 45 deg wall impact reuses tests/test_impact.py's compiled programs in one session:
the same layout (N = 13), batch (3 seeds x 2 speeds) and run control, and normal
speeds 0.2 and 0.7 m/s, whose fastest relative speed 0.7 / sin 45 = 0.99 m/s rounds to
the same 1.0 m/s bound as that file's 1.0 m/s at 90 deg. The parcel checks need no DEM
run: the impact system's masses and sizes, and what DF and FPF count.
"""

import numpy as np
import pytest

from jaxdpi import materials as mat
from jaxdpi import metrics
from jaxdpi.scenarios import agglomerate as ag
from jaxdpi.scenarios import impact as im

SPEC = ag.AgglomerateSpec(factor=13)
QUICK = dict(check_every=5e-6, min_after_contact=10e-6, max_time=80e-6)
SPEEDS = [0.2, 0.7]


@pytest.fixture(scope="module")
def formed():
    return ag.form_agglomerates(SPEC, [0, 1, 2])


def test_oblique_wall_impact_starts_at_45_deg_and_rebounds_forward(formed):
    """Start: velocity (v_n / tan 45, 0, -v_n), lowest surface v_n * approach_time above
    the wall (first contact at approach_time). End: every member settled; the carrier
    leaves the wall (0 < v_z <= v_n: a dissipative bounce), still moving forward but
    slower than it came (wall friction acts against the sliding, 0 < v_x < v_t)."""
    imp = im.ImpactSpec(angle_deg=45, **QUICK)
    for v_n in SPEEDS:
        p = im.wall_impact_particles(SPEC, imp, formed.api_positions[0], v_n)
        v = np.asarray(p.v)
        np.testing.assert_allclose(v, np.tile([v_n, 0.0, -v_n], (SPEC.n_sim + 1, 1)), rtol=1e-15)
        low = np.min(np.asarray(p.x)[:, 2] - np.asarray(p.radius))
        assert low == pytest.approx(v_n * imp.approach_time, rel=1e-9)
    r = im.run_impacts(SPEC, imp, formed.api_positions, SPEEDS, keep_positions=True)
    assert np.all(r.settled) and np.array_equal(r.speed, np.tile(SPEEDS, 3))
    carrier = r.final_v[:, 0]
    assert np.all(carrier[:, 2] > 0) and np.all(carrier[:, 2] <= r.speed)
    assert np.all(carrier[:, 0] > 0) and np.all(carrier[:, 0] < r.speed)
    assert np.all((r.fpf >= 0) & (r.fpf <= r.df + 1e-12) & (r.df <= 1))
    np.testing.assert_allclose(r.size_fraction.sum(1), r.df, atol=1e-12)
    assert r.df[r.speed == 0.7].mean() > r.df[r.speed == 0.2].mean()


def _impact_system(method):
    spec = ag.AgglomerateSpec(factor=13, method=method)
    api = ag.insert_api(
        np.random.default_rng(5), spec.n_sim, spec.carrier_radius, spec.sim_api_radius, (2e-9, 2e-8)
    )
    # touching the carrier (1 nm overlap), as formed API are: inserted ones float 2-20 nm off
    touch = spec.carrier_radius + spec.sim_api_radius - 1e-9
    api = api / np.linalg.norm(api, axis=1, keepdims=True) * touch
    return spec, im.wall_impact_particles(spec, im.ImpactSpec(**QUICK), api, 1.0)


@pytest.mark.parametrize("method", ["representative", "parcel"])
def test_parcel_and_representative_impact_systems_carry_the_130_primaries(method):
    """Both coarse systems carry the carrier and the mass of 130 API of 5 um; parcels as
    10 spheres of weight 1 and radius 13^(1/3) x 2.5 um, representatives as 10 spheres of
    2.5 um and weight 13; the start gap is measured from the (larger) parcel surface."""
    spec, p = _impact_system(method)
    is_api = np.asarray(p.species) == mat.API
    m_api = float(mat.sphere_mass(2.5e-6, spec.density_api))
    assert np.asarray(p.total_mass)[is_api].sum() == pytest.approx(130 * m_api, rel=1e-12)
    radius, weight = np.asarray(p.radius)[is_api], np.asarray(p.weight)[is_api]
    if method == "parcel":
        np.testing.assert_allclose(radius, 2.5e-6 * 13 ** (1 / 3), rtol=1e-12)
        assert np.all(weight == 1.0)
    else:
        np.testing.assert_allclose(radius, 2.5e-6, rtol=1e-12)
        assert np.all(weight == 13.0)
    low = np.min(np.asarray(p.x)[:, 2] - np.asarray(p.radius))
    assert low == pytest.approx(1.0 * im.ImpactSpec().approach_time, rel=1e-9)


def test_dispersion_counts_primaries_and_sizes_a_lone_parcel_by_its_primaries():
    """Three API moved far from the carrier (apart from each other): DF = 3 x 13 / 130
    for both methods. A lone representative API stands for 13 singlets of 5 um (fine,
    FPF = DF). A lone parcel, sized by its primaries (``metrics.primary_radius``, what the
    scenarios use), is 13 singlets too; sized as the 11.8 um sphere it is simulated as,
    it is above the 5 um cut-off (FPF = 0)."""
    out = {}
    for method in ("representative", "parcel"):
        spec, p = _impact_system(method)
        x = np.asarray(p.x).copy()
        for k, i in enumerate((1, 2, 3)):
            x[i] = x[0] + np.array([200e-6 + 40e-6 * k, 0.0, 0.0])
        prim = spec.primaries()
        size = metrics.primary_radius(p.radius, p.weight, prim)
        d = metrics.dispersion(x, p.radius, p.species, prim, size_radius=size)
        sphere = metrics.dispersion(x, p.radius, p.species, prim)
        out[method] = (float(d.df), float(d.fpf), float(sphere.fpf))
        if method == "representative":  # sized exactly as simulated
            np.testing.assert_array_equal(np.asarray(size), np.asarray(p.radius))
    assert out["representative"] == pytest.approx((0.3, 0.3, 0.3), abs=1e-12)
    assert out["parcel"] == pytest.approx((0.3, 0.3, 0.0), abs=1e-12)
