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
