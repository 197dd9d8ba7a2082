"""Microscale impacts: physical sense at small size (coarsened agglomerates).

Small systems (10 representative API of weight 13) keep these quick; the paper-sized
sweep is experiments/fig4_microscale.py.
"""

import numpy as np
import pytest

from jaxdpi.dem import DEMParams
from jaxdpi.scenarios import agglomerate as ag
from jaxdpi.scenarios import impact as im

SPEC = ag.AgglomerateSpec(factor=13)
QUICK = dict(check_every=5e-6, min_after_contact=10e-6, max_time=80e-6)


@pytest.fixture(scope="module")
def formed():
    return ag.form_agglomerates(SPEC, [0, 1, 2])


@pytest.fixture(scope="module")
def wall_runs(formed):
    imp = im.ImpactSpec(**QUICK)
    return im.run_impacts(SPEC, imp, formed.api_positions, [0.2, 1.0])


def test_df_rises_with_speed_and_fpf_below_df(wall_runs):
    r = wall_runs
    assert r.df.shape == (6,) and np.array_equal(r.speed, np.tile([0.2, 1.0], 3))
    slow, fast = r.df[r.speed == 0.2], r.df[r.speed == 1.0]
    assert fast.mean() > slow.mean() + 0.2
    assert np.all(r.fpf <= r.df + 1e-12)
    assert np.all(r.settled)
    assert np.all((r.df >= 0) & (r.df <= 1))
    # size distribution of released API sums to DF
    np.testing.assert_allclose(r.size_fraction.sum(1), r.df, atol=1e-12)


def test_higher_hamaker_lower_df(formed, wall_runs):
    imp = im.ImpactSpec(**QUICK)
    strong = DEMParams.create(hamaker=4e-19)
    # same batch shape as wall_runs: the compiled programs are reused
    r = im.run_impacts(SPEC, imp, formed.api_positions, [0.2, 1.0], params=strong)
    fast = r.speed == 1.0
    assert r.df[fast].mean() < wall_runs.df[fast].mean()
    assert np.all(r.df <= wall_runs.df + 1e-12)


def test_no_cohesion_every_api_leaves(formed):
    imp = im.ImpactSpec(**QUICK)
    r = im.run_impacts(
        SPEC, imp, formed.api_positions, [0.2, 1.0], params=DEMParams.create(hamaker=0.0)
    )
    assert np.all(r.df == 1.0)


@pytest.mark.slow
def test_pair_impact_oblique_runs_and_releases():
    spec = ag.AgglomerateSpec(factor=26)
    a = ag.form_agglomerates(spec, [0])
    b = ag.form_agglomerates(spec, [0 + im.PAIR_SEED_OFFSET])
    imp = im.ImpactSpec(target="agglomerate", angle_deg=45, **QUICK)
    r = im.run_impacts(
        spec, imp, a.api_positions, [1.0], api_b=b.api_positions, keep_positions=True
    )
    assert 0 <= r.fpf[0] <= r.df[0] <= 1
    x = r.final_x[0]
    # the carriers bounced apart (or stuck): they are no longer approaching
    assert np.linalg.norm(x[spec.n_sim + 1] - x[0]) > 2 * spec.carrier_radius * 0.99


def test_bad_inputs_named():
    with pytest.raises(ValueError, match="speed"):
        im.check_speeds([0.5, 0.0])
    with pytest.raises(ValueError, match="speed"):
        im.check_speeds([-1.0])
    with pytest.raises(ValueError, match="cutoff"):
        im.ImpactSpec(cutoff=0.0)
    with pytest.raises(ValueError, match="angle_deg"):
        im.ImpactSpec(angle_deg=0.0)
    with pytest.raises(ValueError, match="target"):
        im.ImpactSpec(target="floor")
