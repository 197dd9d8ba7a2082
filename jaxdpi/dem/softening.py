"""Stiffness softening with the Gu, Ozel & Sundaresan (2016) cohesion correction.

A softer Young's modulus lets the DEM take larger time steps, but it changes how much
energy a cohesive contact absorbs. The correction (docs/physics.md §3) scales the
Hamaker constant near contact by theta = (Y_sim / Y_real)^0.4 and shifts the outer part
of the law by s0:

    F = F_vdw(theta A, s_min)   for s < s_S,min
    F = F_vdw(A, s - s0)        for s_S,min <= s < s_max

with s0 and s_S,min chosen so that the force is continuous at s_S,min and the work of
separation (the integral of F from contact, s = 0, to the cutoff s_max) equals the
real-stiffness value. The friction coefficients are divided by theta (done in the force
kernel). The user guide's tutorial values (s_S,min = 6.2 nm, s0 = 4.4 nm for
theta = 0.3147) satisfy continuity but not the work condition; we solve both conditions
numerically (*documented choice*, see tests/test_softening.py).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from scipy.optimize import brentq

from jaxdpi import materials as mat


def hamaker_potential(hamaker, gap, r_i, r_j):
    """Hamaker (1937) sphere-sphere interaction energy U(s) (J, negative) at surface gap s.

    U = -(A/6) [2 r_i r_j / (z^2 - (r_i + r_j)^2) + 2 r_i r_j / (z^2 - (r_i - r_j)^2)
                + ln((z^2 - (r_i + r_j)^2) / (z^2 - (r_i - r_j)^2))],  z = r_i + r_j + s.
    Its derivative dU/ds is the attractive force magnitude used by the DEM.
    """
    z = r_i + r_j + gap
    a = z**2 - (r_i + r_j) ** 2
    b = z**2 - (r_i - r_j) ** 2
    return -(hamaker / 6.0) * (2 * r_i * r_j / a + 2 * r_i * r_j / b + np.log(a / b))


def _raw_force(hamaker, gap, r_i, r_j):
    from jaxdpi.dem.forces import hamaker_sphere_sphere

    return float(hamaker_sphere_sphere(hamaker, gap, r_i, r_j))


def work_of_separation(hamaker, s_min, s_max, r_i, r_j, theta=1.0, s_shift=0.0, s_soft=None):
    """Work (J) to pull a pair from contact (s = 0) to the cutoff s_max against the
    (possibly softened) saturated van der Waals force."""
    s_soft = s_min if s_soft is None else s_soft
    inner = theta * _raw_force(hamaker, s_min, r_i, r_j) * s_soft
    # integral of F(A, s - s0) over [s_soft, s_max] = U(s_max - s0) - U(s_soft - s0)
    outer = hamaker_potential(hamaker, s_max - s_shift, r_i, r_j) - hamaker_potential(
        hamaker, s_soft - s_shift, r_i, r_j
    )
    return inner + outer


def softening_gaps(theta, s_min, r_i, r_j, cohesion_range=1.0, hamaker=1e-19):
    """Solve the Gu et al. conditions for (s0, s_S,min) in metres.

    Args:
        theta: (Y_sim / Y_real)^0.4, in (0, 1].
        s_min: minimum separation (m). r_i, r_j: radii of the reference pair (m).
        cohesion_range: cutoff s_max in units of R*.
        hamaker: any positive value (the conditions are linear in A).

    Returns:
        (s_shift, s_soft): s0 and s_S,min (m). theta = 1 gives (0, s_min).
    """
    if not 0 < theta <= 1:
        raise ValueError(f"theta must be in (0, 1], got {theta}")
    if theta == 1.0:
        return 0.0, float(s_min)
    r_star = r_i * r_j / (r_i + r_j)
    s_max = cohesion_range * r_star
    target_force = theta * _raw_force(hamaker, s_min, r_i, r_j)
    # Continuity: F(A, u) = theta F(A, s_min) with u = s_soft - s0 (F decreases with u).
    u = brentq(
        lambda g: _raw_force(hamaker, g, r_i, r_j) - target_force,
        s_min,
        s_max,
        xtol=1e-22,
        rtol=1e-14,
    )
    w_real = work_of_separation(hamaker, s_min, s_max, r_i, r_j)

    def mismatch(s_soft):
        return (
            work_of_separation(hamaker, s_min, s_max, r_i, r_j, theta, s_soft - u, s_soft) - w_real
        )

    s_soft = brentq(mismatch, u, 0.5 * s_max, xtol=1e-22, rtol=1e-14)
    return float(s_soft - u), float(s_soft)


def soften(
    params,
    young_sim,
    r_i=mat.PAPER_API_DIAMETER / 2,
    r_j=mat.PAPER_CARRIER_DIAMETER / 2,
    cohesion_range=1.0,
):
    """Parameters with every modulus scaled to ``young_sim`` (Pa, referred to the API
    modulus) and the Gu et al. correction switched on.

    The gaps are solved for the reference pair (r_i, r_j), by default a paper API on a
    paper carrier; they depend on the pair only through terms of order s/R (< 1e-3).
    """
    young_real = float(np.asarray(params.young)[mat.API])
    if not 0 < young_sim <= young_real:
        raise ValueError(
            f"young_sim must be in (0, {young_real:g}] Pa (the real modulus), got {young_sim}"
        )
    ratio = young_sim / young_real
    theta = ratio**0.4
    s_shift, s_soft = softening_gaps(theta, float(params.s_min), r_i, r_j, cohesion_range)
    return eqx.tree_at(
        lambda p: (p.young, p.young_wall, p.soft_theta, p.soft_shift, p.soft_gap),
        params,
        (
            params.young * ratio,
            params.young_wall * ratio,
            jnp.asarray(theta),
            jnp.asarray(s_shift),
            jnp.asarray(s_soft),
        ),
    )
