"""Dose bookkeeping (paper Tables 4-5) and the settled dose pile (PHYSICS.md section 6)."""

import dataclasses

import numpy as np
import pytest

from jaxdpi import materials as mat
from jaxdpi import metrics
from jaxdpi.dem import DEMParams
from jaxdpi.dem.softening import soften
from jaxdpi.scenarios import agglomerate as ag
from jaxdpi.scenarios import pile as pl
from jaxdpi.scenarios.dose import DoseSpec, paper_table, round_sig

# Paper Table 4 (5 um API) and Table 5 (2 um API), as printed:
# (parcel N, carrier parcels, API parcels, representative N, carriers, representative API)
TABLE4 = [
    (1, 1.3e4, 1.7e6, 1, 1.3e4, 1.7e6),
    (8, 1.6e3, 2.1e5, 10, 1.3e4, 1.7e5),
    (15.625, 8.3e2, 1.1e5, 18.57, 1.3e4, 9.1e4),
    (27, 4.8e2, 6.3e4, 26, 1.3e4, 6.5e4),
]
TABLE5 = [
    (1, 1.3e4, 2.6e7, 1, 1.3e4, 2.6e7),
    (100, 1.3e2, 2.6e5, 100, 1.3e4, 2.6e5),
    (200, 65, 1.3e5, 200, 1.3e4, 1.3e5),
    (400, 33, 6.6e4, 400, 1.3e4, 6.5e4),
]


@pytest.mark.parametrize("api_diameter, table", [(5e-6, TABLE4), (2e-6, TABLE5)])
def test_paper_tables_to_two_significant_figures(api_diameter, table):
    rows = paper_table(api_diameter)
    keys = ("parcel_factor", "carrier_parcels", "api_parcels", "rep_factor", "carriers", "rep_api")
    for row, printed in zip(rows, table, strict=True):
        for key, value in zip(keys, printed, strict=True):
            got = row[key]
            if key.endswith("factor"):
                assert got == pytest.approx(value, rel=1e-3), key
            else:
                assert round_sig(got) == pytest.approx(value), (key, got, value)


def test_dose_from_mass_and_methods():
    d = DoseSpec(dose_mg=3.5)
    assert d.n_carriers_primary == 12821 and d.n_api_per_carrier == 129
    assert d.carrier_mass_mg == pytest.approx(3.5, rel=1e-4)
    # formulation basis: the API mass is part of the 3.5 mg
    assert DoseSpec(dose_mg=3.5, mass_basis="formulation").n_carriers_primary == 12246
    rep = DoseSpec(n_carriers=50, api_per_carrier=130, method="representative", factor=10)
    assert (rep.carrier_entities, rep.api_entities, rep.api_weight) == (50, 650, 10.0)
    par = DoseSpec(n_carriers=50, api_per_carrier=130, method="parcel", factor=8)
    assert (par.carrier_entities, par.api_entities, par.api_weight) == (7, 910, 1.0)
    assert par.carrier_sim_diameter == pytest.approx(140e-6)
    assert par.api_sim_diameter == pytest.approx(10e-6)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({}, "exactly one of dose_mg"),
        ({"dose_mg": 3.5, "n_carriers": 10}, "exactly one of dose_mg"),
        ({"dose_mg": -1.0}, "dose_mg must be"),
        ({"n_carriers": 2.5}, "n_carriers must be an integer"),
        ({"n_carriers": 4, "api_diameter": 80e-6}, "api_diameter must be < carrier_diameter"),
        ({"n_carriers": 4, "density_api": 0.0}, "density_api must be"),
        ({"n_carriers": 4, "mass_fraction": 1.2}, r"mass_fraction must be in \(0, 1\)"),
        ({"n_carriers": 4, "method": "dem"}, "method must be one of"),
        ({"n_carriers": 4, "factor": 0.5, "method": "parcel"}, "factor .* must be >= 1"),
        ({"n_carriers": 4, "factor": 2}, "must be 1 for method 'full'"),
        (
            {"n_carriers": 4, "method": "representative", "factor": 10},
            r"N = 10\) does not divide the API count per carrier \(129\)",
        ),
    ],
)
def test_dose_validation_names_the_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DoseSpec(**kwargs)


# ------------------------------------------------------------------ pile (insertion)
N_API = 20


def _templates(dose, n=2, seed=0):
    """Unformed templates (API at 2-20 nm from the carrier): cheap stand-ins for the
    insertion tests; the settle test lands them through cohesion."""
    spec = pl.template_spec(dose)
    pos = [
        ag.insert_api(
            np.random.default_rng(seed + k),
            spec.n_sim,
            spec.carrier_radius,
            spec.sim_api_radius,
            (2e-9, 20e-9),
        )
        for k in range(n)
    ]
    return ag.Formed(np.asarray(pos), np.arange(n), {})


def _inserted(dose, **kw):
    return pl.build_pile(dose, templates=_templates(dose), settle=False, **kw)


def _check_no_overlap(x, r, tol=1e-12):
    d = np.linalg.norm(x[:, None] - x[None], axis=-1) + np.eye(len(x))
    gaps = d - r[:, None] - r[None]
    return gaps.min()


def test_insertion_has_no_overlaps_and_is_in_the_cone():
    dose = DoseSpec(n_carriers=8, api_per_carrier=N_API)
    p = _inserted(dose)
    x, r = np.asarray(p.particles.x), np.asarray(p.particles.radius)
    sp = np.asarray(p.particles.species)
    assert (sp == mat.CARRIER).sum() == 8 and len(x) == 8 * (N_API + 1)
    assert _check_no_overlap(x, r) >= 1e-9  # insert_gap 2 nm, minus rounding
    cone = pl.Cone()
    assert np.all(cone.contains(x[sp == mat.CARRIER]))
    # above the floor and inside the round tube; the lowest agglomerates rest on the
    # tube's floor (plane or curved tube) within the insert gap (bottom-up fill)
    gaps = [np.asarray(w.distance(p.particles.x)[0]) - r for w in pl.tube_walls()]
    assert min(g.min() for g in gaps) >= 0
    assert np.min(np.minimum(*gaps)) < 3e-9
    # agglomerate ids and primaries
    assert np.array_equal(np.bincount(p.agglomerate), np.full(8, N_API + 1))
    assert np.all(p.primaries == 1)
    # seeded
    q = _inserted(dose)
    assert np.array_equal(np.asarray(q.particles.x), x)


def test_representative_pile_keeps_the_full_carriers_and_weights_api():
    full = DoseSpec(n_carriers=6, api_per_carrier=N_API)
    rep = full.with_method("representative", 10)
    pf, pr = _inserted(full), _inserted(rep)
    cf = np.asarray(pf.particles.species) == mat.CARRIER
    cr = np.asarray(pr.particles.species) == mat.CARRIER
    assert np.array_equal(np.asarray(pf.particles.x)[cf], np.asarray(pr.particles.x)[cr])
    assert np.array_equal(np.asarray(pf.particles.radius)[cf], np.asarray(pr.particles.radius)[cr])
    w = np.asarray(pr.particles.weight)
    assert np.all(w[cr] == 1) and np.all(w[~cr] == 10)
    assert (~cr).sum() == 6 * N_API // 10
    assert np.all(pr.primaries[~cr] == 10) and np.all(pr.primaries[cr] == 1)
    # representative API sit where full API sit (a subset of the same agglomerates)
    xf = np.asarray(pf.particles.x)[~cf]
    xr = np.asarray(pr.particles.x)[~cr]
    dmin = np.min(np.linalg.norm(xr[:, None] - xf[None], axis=-1), axis=1)
    assert dmin.max() < 1e-15


def test_parcel_pile_sizes():
    dose = DoseSpec(n_carriers=16, api_per_carrier=N_API, method="parcel", factor=8)
    p = _inserted(dose)
    sp = np.asarray(p.particles.species)
    r = np.asarray(p.particles.radius)
    assert (sp == mat.CARRIER).sum() == 2 and (sp == mat.API).sum() == 2 * N_API
    assert np.allclose(r[sp == mat.CARRIER], 70e-6)  # 8^(1/3) x 35 um
    assert np.allclose(r[sp == mat.API], 5e-6)
    assert np.all(np.asarray(p.particles.weight) == 1) and np.all(p.primaries == 8)
    assert _check_no_overlap(np.asarray(p.particles.x), r) > 0


def test_bad_pile_input_is_refused_before_any_work():
    with pytest.raises(ValueError, match=r"carriers do not fit in the cone.*at most about \d+"):
        pl.build_pile(DoseSpec(n_carriers=5000, api_per_carrier=N_API), settle=False)
    small = pl.Cone(base_radius=0.2e-3, height=0.2e-3)
    with pytest.raises(ValueError, match=r"only \d+ of 30 carriers fit"):
        _inserted(DoseSpec(n_carriers=30, api_per_carrier=N_API), cone=small)
    # a cone outside the tube (its base 5 mm off the axis): inside a wall
    off = pl.Cone(base_centre=(39e-3, 5e-3, 0.0))
    with pytest.raises(ValueError, match="inside a wall"):
        _inserted(DoseSpec(n_carriers=2, api_per_carrier=N_API), cone=off)
    with pytest.raises(
        ValueError, match=r"N = 3\) does not divide the API count per carrier \(20\)"
    ):
        DoseSpec(n_carriers=2, api_per_carrier=N_API, method="representative", factor=3)
    rep = DoseSpec(n_carriers=2, api_per_carrier=N_API, method="representative", factor=20 / 3)
    with pytest.raises(ValueError, match="must be an integer dividing"):
        pl.build_pile(rep, settle=False)
    with pytest.raises(ValueError, match="templates hold"):
        pl.build_pile(
            DoseSpec(n_carriers=2, api_per_carrier=10), templates=_templates(rep), settle=False
        )


def test_particles_inside_a_wall_are_named():
    from jaxdpi.dem import PlaneWall

    x = np.array([[0.0, 0.0, 10e-6], [0.0, 0.0, 100e-6]])
    with pytest.raises(ValueError, match="particle 0 .* inside wall 0"):
        pl.check_inside_walls(x, np.array([35e-6, 35e-6]), (PlaneWall((0, 0, 0), (0, 0, 1)),))


# ------------------------------------------------------------------ pile (settling)
def test_settled_pile_is_at_rest_on_the_floor():
    # Two full agglomerates on a flat floor, softened (Y = 1e7 Pa, dt ~ 33 ns); they tip
    # onto three contacts and come to rest within ~4 ms.
    dose = DoseSpec(n_carriers=2, api_per_carrier=N_API)
    params = soften(DEMParams.create(), 1e7)
    walls = (pl.tube_walls()[0],)
    p = pl.build_pile(
        dose, templates=_templates(dose), walls=walls, params=params, max_settle_time=10e-3
    )
    st = p.stats
    assert st["settled"] and st["settle_time"] >= 0.5e-3
    # the criterion: KE below tolerance at every check of the last window
    hist = st["ke_history"]
    window = hist[hist[:, 0] >= st["settle_time"] - 0.5e-3 - 1e-12]
    assert np.all(window[:, 1] <= 1e-4 * st["ke_reference"]) and st["ke_stop"] == hist[-1, 1]
    assert np.all(np.asarray(p.particles.v) == 0)
    x, r = np.asarray(p.particles.x), np.asarray(p.particles.radius)
    # resting on the floor: every cluster touches it (gap below the link distance)
    labels = np.asarray(metrics.cluster_labels(p.particles.x, p.particles.radius))
    on_floor = x[:, 2] - r < 1e-8
    assert np.all(np.isin(labels, labels[on_floor]))
    assert np.min(x[:, 2] - r) > -1e-7  # no deep wall overlap
    # every API attached to its carrier's cluster
    same = labels == labels[np.asarray(p.particles.species) == mat.CARRIER][p.agglomerate]
    assert np.all(same)


@pytest.mark.slow
def test_formed_pile_of_eight_settles_in_the_tube():
    dose = DoseSpec(n_carriers=8, api_per_carrier=N_API)
    params = soften(DEMParams.create(), 1e7)
    p = pl.build_pile(dose, params=params, n_templates=2, max_settle_time=20e-3)
    assert p.stats["settled"]
    assert dataclasses.asdict(p.dose) == dataclasses.asdict(dose)


def _circles_drawn(ax, colour):
    """(centres (K, 2), radii (K,)) of the circles in ``ax``'s collections of one colour,
    read back from the drawn paths (data units)."""
    from matplotlib.colors import to_rgba

    centres, radii = [], []
    for coll in ax.collections:
        if not np.allclose(coll.get_facecolor()[0][:3], to_rgba(colour)[:3]):
            continue
        for path in coll.get_paths():
            lo, hi = path.vertices.min(0), path.vertices.max(0)
            centres.append((lo + hi) / 2)
            radii.append((hi - lo) / 2)
    return np.asarray(centres).reshape(-1, 2), np.asarray(radii).reshape(-1, 2)


def test_fig7_draws_every_sphere_where_it_is(tmp_path, monkeypatch):
    """Each panel of fig7 draws one circle per particle at its projected centre with its
    true radius (mm), carriers and API in their colours, and names the counts."""
    import matplotlib.pyplot as plt

    from jaxdpi.plot import pile as plot_pile
    from jaxdpi.plot.pile import API_COLOUR, CARRIER_COLOUR, fig7

    full = DoseSpec(n_carriers=6, api_per_carrier=N_API)
    piles = {
        "full": _inserted(full),
        "parcel N = 8": _inserted(
            DoseSpec(n_carriers=16, api_per_carrier=N_API, method="parcel", factor=8)
        ),
    }
    figures, close = [], plt.close
    monkeypatch.setattr(plot_pile.plt, "close", lambda fig: figures.append(fig))
    out = fig7(piles, tmp_path / "fig7.png")
    assert out.exists() and out.stat().st_size > 5000
    (fig,) = figures
    axes = np.asarray(fig.axes[: 2 * len(piles)]).reshape(2, len(piles))
    try:
        for c, pile in enumerate(piles.values()):
            p = pile.particles
            x, r, sp = (np.asarray(a) for a in (p.x, p.radius, p.species))
            assert f"({(sp == 0).sum()} carriers, {(sp == 1).sum()} API)" in axes[0, c].get_title()
            for row, cols in ((0, [0, 2]), (1, [0, 1])):
                for species, colour in ((0, CARRIER_COLOUR), (1, API_COLOUR)):
                    centres, radii = _circles_drawn(axes[row, c], colour)
                    want = x[sp == species][:, cols] * 1e3
                    # drawn in painter's order: compare as sets, sorted the same way
                    key_d, key_w = np.lexsort(centres.T[::-1]), np.lexsort(want.T[::-1])
                    np.testing.assert_allclose(centres[key_d], want[key_w], rtol=0, atol=1e-9)
                    np.testing.assert_allclose(
                        radii[key_d], np.c_[r, r][sp == species][key_w] * 1e3, rtol=1e-6
                    )
    finally:
        close(fig)


def test_fitted_cone_and_the_section6_cone_capacity():
    # PHYSICS.md section 6 cone: ~1.8e3 agglomerates of 80 um at most -- not the paper's 1.3e4
    assert 1000 < pl.cone_capacity(pl.Cone(), 40e-6) < 2500
    cone = pl.fitted_cone(50, 40e-6, fill=0.3)
    assert cone.height / cone.base_radius == pytest.approx(1.25)
    assert pl.cone_capacity(cone, 40e-6) >= 50 and cone.base_radius < 0.8e-3
