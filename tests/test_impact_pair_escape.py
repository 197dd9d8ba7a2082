"""Agglomerate-agglomerate impacts and the escape rule's "changes nothing but the cost".

One small pair case (N = 13: two carriers with 10 representative API each, seeds 0-2
against seeds 0-2 + PAIR_SEED_OFFSET, 90 deg, each body at 1 m/s), run twice: with the
escape rule (ImpactSpec's default escape_gap = 5 um) and without it (escape_gap = 0,
documented in jaxdpi/scenarios/impact.py). The formation has the layout and batch size
of tests/test_impact.py (its compiled program is reused in one session); the pair
impact compiles once for both runs.
"""

import numpy as np
import pytest

from jaxdpi.scenarios import _impact_run
from jaxdpi.scenarios import agglomerate as ag
from jaxdpi.scenarios import impact as im

SPEC = ag.AgglomerateSpec(factor=13)
QUICK = dict(check_every=5e-6, min_after_contact=10e-6, max_time=80e-6)
SEEDS = [0, 1, 2]


@pytest.fixture(scope="module")
def runs():
    """{escape_gap: (ImpactResult, final batched DEMState)} for escape on and off."""
    a = ag.form_agglomerates(SPEC, SEEDS)
    b = ag.form_agglomerates(SPEC, np.asarray(SEEDS) + im.PAIR_SEED_OFFSET)
    out = {}
    real_drive = _impact_run.drive  # where the batched loop looks it up
    for gap in (im.ImpactSpec().escape_gap, 0.0):
        final = []

        def spy(*args, _final=final, **kw):  # the loop's last state (active, pair lists)
            run = real_drive(*args, **kw)
            _final.append(run.dem)
            return run

        imp = im.ImpactSpec(target="agglomerate", escape_gap=gap, **QUICK)
        _impact_run.drive = spy
        try:
            r = im.run_impacts(
                SPEC, imp, a.api_positions, [1.0], api_b=b.api_positions, keep_positions=True
            )
        finally:
            _impact_run.drive = real_drive
        out[gap] = (r, final[-1])
    return out


def test_pair_impact_bounces_conserves_momentum_and_releases(runs):
    """Two bodies at +-1 m/s along x: they end receding (A back along -x, B along +x),
    total momentum stays zero to round-off (no walls, no gravity; frozen API keep their
    momentum), and some API are released."""
    r, _ = runs[im.ImpactSpec().escape_gap]
    a, b = im.carrier_indices(SPEC, im.ImpactSpec(target="agglomerate"))
    assert r.df.shape == (3,) and np.all(r.settled)
    v = r.final_v
    assert np.all(v[:, a, 0] < -0.5) and np.all(v[:, b, 0] > 0.5)  # e ~ 0.85 bounce
    one = ag.agglomerate_particles(SPEC, np.zeros((SPEC.n_sim, 3)))
    m = np.tile(np.asarray(one.total_mass), 2)  # the same masses in every member
    p = np.einsum("n,bnk->bk", m, v)
    scale = m.sum() * 1.0  # |initial momentum| of each body is m_body * 1 m/s
    assert np.all(np.abs(p) < 1e-12 * scale), p / scale
    assert np.all(r.df > 0) and np.all(r.fpf <= r.df + 1e-12)
    np.testing.assert_allclose(r.size_fraction.sum(1), r.df, atol=1e-12)


def test_escape_rule_changes_nothing_but_the_cost(runs):
    """The same impacts with the escape rule on and off give the same DF, FPF, size
    fractions, cluster counts, stopping times and final velocities; with it on, some API
    were frozen (inactive) and hold no pair (they no longer cost anything).

    Tolerance: a frozen API is beyond every force's range (5 um > the van der Waals
    cutoff R* < 2.5 um) and recedes from everything, so its only effect on the others is
    the exact zeros its out-of-range pairs would add: the velocities agree to 1e-12 m/s
    (measured: bit for bit on CPU). One API's impulse on a carrier would change the
    carrier's velocity by ~ 13 (2.5/35)^3 x 0.1 m/s ~ 5e-4 m/s, 8 orders above that.
    """
    on, st_on = runs[im.ImpactSpec().escape_gap]
    off, st_off = runs[0.0]
    for field in ("df", "fpf", "size_fraction", "n_clusters", "settled", "steps", "t_end"):
        np.testing.assert_array_equal(getattr(on, field), getattr(off, field), err_msg=field)
    np.testing.assert_allclose(on.final_v, off.final_v, rtol=0, atol=1e-12)
    np.testing.assert_allclose(on.final_x, off.final_x, rtol=0, atol=1e-15)
    active_on = np.asarray(st_on.particles.active)
    active_off = np.asarray(st_off.particles.active)
    assert np.all(active_off), "escape_gap = 0 must freeze nothing"
    assert active_on.sum() < active_off.sum(), "this case must exercise the rule"
    frozen = np.flatnonzero(~active_on.reshape(-1)) % active_on.shape[1]
    member = np.flatnonzero(~active_on.reshape(-1)) // active_on.shape[1]
    species = np.tile(
        np.asarray(ag.agglomerate_particles(SPEC, np.zeros((SPEC.n_sim, 3))).species), 2
    )
    assert np.all(species[frozen] == 1)  # only API are frozen, never a carrier
    for k, i in zip(member, frozen, strict=True):
        for pl in st_on.pair_lists:
            assert i not in np.asarray(pl.i[k]) and i not in np.asarray(pl.j[k])
    pairs_on = sum(np.asarray(pl.count) for pl in st_on.pair_lists)
    pairs_off = sum(np.asarray(pl.count) for pl in st_off.pair_lists)
    assert np.all(pairs_on <= pairs_off)
