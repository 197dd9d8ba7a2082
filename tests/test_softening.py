"""Gu et al. softening correction: continuity and equal work of separation."""

import numpy as np
import pytest
from scipy.integrate import quad

from jaxdpi.dem import DEMParams
from jaxdpi.dem.forces import cohesion_magnitude, hamaker_sphere_sphere
from jaxdpi.dem.softening import soften, softening_gaps

R_I, R_J = 2.5e-6, 35e-6


def _force(params, gap):
    r_star = R_I * R_J / (R_I + R_J)
    return float(
        cohesion_magnitude(
            lambda a, s: hamaker_sphere_sphere(a, s, R_I, R_J),
            params.hamaker,
            gap,
            params.s_min,
            r_star,
            params.soft_theta,
            params.soft_shift,
            params.soft_gap,
        )
    )


def _work(params):
    """Integral of our force kernel from contact to the cutoff (independent of the
    closed-form potential the solver uses)."""
    r_star = R_I * R_J / (R_I + R_J)
    breaks = sorted({float(params.s_min), float(params.soft_gap)})
    edges = [0.0] + breaks + [1e-8, 1e-7, 1e-6, r_star]
    return sum(
        quad(lambda s: _force(params, s), a, b, epsabs=0, epsrel=1e-11, limit=200)[0]
        for a, b in zip(edges[:-1], edges[1:])
    )


@pytest.mark.parametrize("young_sim", [5e8, 1e8, 1e7])
def test_softened_contact_has_real_work_of_separation(young_sim):
    real = DEMParams.create(hamaker=1e-19)
    soft = soften(real, young_sim, R_I, R_J)
    theta = (young_sim / 1e9) ** 0.4
    assert float(soft.soft_theta) == pytest.approx(theta)
    assert float(soft.young[1]) == pytest.approx(young_sim)
    assert _work(soft) == pytest.approx(_work(real), rel=1e-6)
    # Continuity at s_S,min and the near-contact scaling by theta.
    s_soft = float(soft.soft_gap)
    assert _force(soft, s_soft * (1 - 1e-9)) == pytest.approx(
        _force(soft, s_soft * (1 + 1e-9)), rel=1e-6
    )
    assert _force(soft, 0.0) == pytest.approx(theta * _force(real, 0.0), rel=1e-12)


def test_softening_gaps_documented_tutorial_case():
    """theta = 0.3147: the tutorial's s_S,min - s0 = 1.8 nm is the continuity gap; our
    work-matching solution keeps that difference but moves both."""
    s0, s_soft = softening_gaps(0.3147, 1e-9, R_I, R_J)
    assert s_soft - s0 == pytest.approx(1e-9 / np.sqrt(0.3147), rel=2e-3)  # Derjaguin limit
    assert 0 < s0 < s_soft


def test_softened_impact_accepts_its_own_time_step():
    """The impact Simulation checks dt against the run's (softened) moduli, not the
    paper's: the advisor's step at 1e7 Pa is refused for 1e9 Pa."""
    from jaxdpi.dem import UnsafeTimeStepError
    from jaxdpi.scenarios.agglomerate import AgglomerateSpec
    from jaxdpi.scenarios.impact import _impact_simulation, _stiffness_key

    spec = AgglomerateSpec(factor=13)
    soft = soften(DEMParams.create(hamaker=1e-19, gravity=(0.0, 0.0, 0.0)), 1e7)
    sim = _impact_simulation(spec, "wall", 2e-6, 2e-8, False, 1.0, stiffness=_stiffness_key(soft))
    assert sim.dt == 2e-8
    with pytest.raises(UnsafeTimeStepError):
        _impact_simulation(spec, "wall", 2e-6, 2e-8, False, 1.0)


@pytest.mark.slow  # ~25 s CPU (compilation), over a minute on a loaded 2-core machine
def test_resettle_under_softened_stiffness_keeps_the_configuration():
    """Re-equilibrating a stiff-formed agglomerate at 1e7 Pa (Gu-corrected) deepens
    every API-carrier overlap to the soft equilibrium (about (theta / ratio)^(2/3) =
    6.3x the real 1.04 nm) and moves the API only radially."""
    from jaxdpi.scenarios import agglomerate as ag

    spec = ag.AgglomerateSpec(factor=13)  # 10 API
    rng = np.random.default_rng(3)
    d = ag.insert_api(rng, spec.n_sim, spec.carrier_radius, spec.sim_api_radius, (0.0, 0.0))
    unit = d / np.linalg.norm(d, axis=1, keepdims=True)
    start = unit * (spec.carrier_radius + spec.sim_api_radius - 1.04e-9)  # real overlap
    soft = soften(DEMParams.create(hamaker=1e-19), 1e7)
    g = ag.resettle_agglomerates(spec, start, soft)
    assert np.all(g.stats["attached"] == 1.0)
    overlap = spec.carrier_radius + spec.sim_api_radius - np.linalg.norm(g.api_positions[0], axis=1)
    assert np.all((overlap > 5e-9) & (overlap < 8e-9))
    shift = g.api_positions[0] - start
    sideways = shift - np.sum(shift * unit, axis=1, keepdims=True) * unit
    assert np.max(np.linalg.norm(sideways, axis=1)) < 1e-10
