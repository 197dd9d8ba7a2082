"""Force laws against analytic formulas (no time integration)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi import materials as mat
from jaxdpi.dem.forces import (
    cohesion_magnitude,
    hamaker_sphere_sphere,
    hamaker_sphere_wall,
    hertz_coefficients,
)
from jaxdpi.dem.softening import hamaker_potential

A = 1e-19
S_MIN = 1e-9


def numerical_force_from_potential(gap, r_i, r_j, h_rel=1e-5):
    """Independent reference: -dU/dz of Hamaker's (1937) sphere-sphere potential by a
    central difference (force magnitude dU/ds, attractive)."""
    h = gap * h_rel
    return (hamaker_potential(A, gap + h, r_i, r_j) - hamaker_potential(A, gap - h, r_i, r_j)) / (
        2 * h
    )


@pytest.mark.parametrize("r_i,r_j", [(2.5e-6, 35e-6), (2.5e-6, 2.5e-6), (1e-6, 35e-6)])
@pytest.mark.parametrize("gap", [1.5e-9, 1e-8, 1e-7, 1e-6])
def test_hamaker_force_is_derivative_of_hamaker_potential(r_i, r_j, gap):
    ours = float(hamaker_sphere_sphere(A, gap, r_i, r_j))
    ref = numerical_force_from_potential(gap, r_i, r_j)
    assert ours == pytest.approx(ref, rel=1e-6)


def test_hamaker_force_small_gap_limit():
    """For s << R the full law tends to A R* / (6 s^2) (Derjaguin limit)."""
    r_i, r_j, gap = 2.5e-6, 35e-6, 1e-10
    r_star = r_i * r_j / (r_i + r_j)
    assert float(hamaker_sphere_sphere(A, gap, r_i, r_j)) == pytest.approx(
        A * r_star / (6 * gap**2), rel=1e-4
    )


def test_cohesion_saturates_below_s_min_and_cuts_off_at_r_star():
    r_i, r_j = 2.5e-6, 35e-6
    r_star = r_i * r_j / (r_i + r_j)
    gaps = jnp.array(
        [-5e-9, -1e-12, 0.0, 0.5e-9, 1e-9, 3e-9, 0.5 * r_star, 0.999 * r_star, r_star, 2 * r_star]
    )
    f = cohesion_magnitude(
        lambda a, s: hamaker_sphere_sphere(a, s, r_i, r_j), A, gaps, S_MIN, r_star, 1.0, 0.0, S_MIN
    )
    f = np.asarray(f)
    saturated = float(hamaker_sphere_sphere(A, S_MIN, r_i, r_j))
    np.testing.assert_allclose(f[:5], saturated, rtol=1e-14)  # overlap, contact, below s_min
    for k in (5, 6, 7):
        assert f[k] == pytest.approx(
            numerical_force_from_potential(float(gaps[k]), r_i, r_j), rel=1e-6
        )
    assert f[8] == 0.0 and f[9] == 0.0


def test_wall_cohesion_formula():
    r = 2.5e-6
    gaps = jnp.array([0.0, 2e-9, 1e-7, 1.1 * r])
    f = np.asarray(
        cohesion_magnitude(
            lambda a, s: hamaker_sphere_wall(a, s, r), A, gaps, S_MIN, r, 1.0, 0.0, S_MIN
        )
    )
    expected = [A * r / (6 * S_MIN**2), A * r / (6 * 4e-18), A * r / (6 * 1e-14), 0.0]
    np.testing.assert_allclose(f, expected, rtol=1e-12)


def test_hertz_coefficients_match_formulas():
    y = float(mat.effective_young(1e9, 0.35, 1e9, 0.35))
    g = float(mat.effective_shear(1e9, 0.35, 1e9, 0.35))
    assert y == pytest.approx(1e9 / (2 * (1 - 0.35**2)))
    assert g == pytest.approx(1e9 / (4 * (2 - 0.35) * (1 + 0.35)))
    beta = float(mat.damping_beta(0.85))
    assert beta == pytest.approx(np.log(0.85) / np.sqrt(np.log(0.85) ** 2 + np.pi**2))
    delta, r, m = 2e-9, 1.25e-6, 5e-14
    c = hertz_coefficients(jnp.array([delta]), y, g, r, m, beta)
    sn = 2 * y * np.sqrt(r * delta)
    np.testing.assert_allclose(c.k_n, 4 / 3 * y * np.sqrt(r * delta), rtol=1e-14)
    np.testing.assert_allclose(c.k_t, 8 * g * np.sqrt(r * delta), rtol=1e-14)
    np.testing.assert_allclose(c.gamma_n, -2 * np.sqrt(5 / 6) * beta * np.sqrt(sn * m), rtol=1e-14)


def test_contact_onset_gradients_match_finite_differences():
    """d/d(delta) of the coefficients: 0 at and below contact onset, the central finite
    difference inside contact.

    For delta <= 0 every coefficient is identically 0, so the derivative there is 0 (at
    delta = 0 exactly that is the one-sided derivative from the no-contact side: from
    the contact side gamma ~ delta^(1/4) has an infinite slope, and a plain sqrt would
    give nan). Inside contact the terms are powers delta^p (p = 1/4, 1/2, 3/2), all with
    positive derivatives (no cancellation); with h = 1e-3 delta the central difference's
    truncation error is at most (p-1)(p-2) h^2 / (6 delta^2) = 2.2e-7 relative (p = 1/4)
    and its round-off ~ 1e-16 delta / h = 1e-13, hence rtol 1e-6.
    """

    def kn_force(delta):
        c = hertz_coefficients(delta, 5e8, 2e8, 1e-6, 1e-13, -0.05)
        return jnp.sum(c.k_n * delta + c.gamma_n + c.k_t)

    delta = jnp.array([-1e-9, 0.0, 1e-10, 1e-9])
    g = np.asarray(jax.grad(kn_force)(delta))
    assert np.all(g[:2] == 0.0)
    below = -1e-9 + 1e-10 * jnp.array([1.0, -1.0])  # both sides still out of contact
    assert float(kn_force(below[:1]) - kn_force(below[1:])) == 0.0
    for k in (2, 3):
        d, h = float(delta[k]), 1e-3 * float(delta[k])
        fd = (kn_force(jnp.array([d + h])) - kn_force(jnp.array([d - h]))) / (2 * h)
        assert g[k] > 0
        assert g[k] == pytest.approx(float(fd), rel=1e-6)
