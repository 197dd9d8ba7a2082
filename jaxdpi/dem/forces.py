"""Contact and cohesion force laws, evaluated for arrays of pairs (docs/physics.md §2–3).

All functions act on one *primary* pair at primary sizes (the representative weight
is applied by the caller, see :mod:`jaxdpi.dem.interactions`). Shapes: ``(P,)`` for
scalars per pair, ``(P, 3)`` for vectors. Units SI.

Conventions
-----------
* ``n`` is the unit normal pointing from partner j to particle i (for a wall: from
  the wall into the particle).
* ``delta`` is the overlap (m), positive in contact; ``gap = -delta``.
* Forces returned are the forces *on i*; j receives the opposite.
* The Hertz normal force is not clipped at zero (LIGGGHTS' default): during the end
  of unloading the damping may make it briefly attractive. This is what the
  restitution mapping ``beta(e)`` was derived for.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

SQRT_FIVE_SIXTHS = jnp.sqrt(5.0 / 6.0)
TANGENTIAL_CAPS = ("liggghts", "total")


def safe_sqrt(x):
    """sqrt(max(x, 0)) whose gradient stays finite at and below zero (double-where)."""
    positive = x > 0.0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def safe_norm(v, axis=-1):
    """Euclidean norm with a finite (zero) gradient at v = 0."""
    sq = jnp.sum(v * v, axis=axis)
    return safe_sqrt(sq)


def safe_unit(v, axis=-1):
    """v / |v|, and 0 where |v| = 0, with finite gradients everywhere."""
    norm = safe_norm(v, axis=axis)
    return v / jnp.where(norm > 0.0, norm, 1.0)[..., None]


def tangential_part(v, n):
    """Component of v (P,3) orthogonal to the unit normal n (P,3)."""
    return v - jnp.sum(v * n, axis=-1, keepdims=True) * n


class HertzCoefficients(NamedTuple):
    """Hertz-Mindlin spring and dashpot coefficients for overlaps delta (all (P,))."""

    k_n: jnp.ndarray  # N/m, so that k_n * delta is the elastic normal force
    gamma_n: jnp.ndarray  # kg/s
    k_t: jnp.ndarray  # N/m
    gamma_t: jnp.ndarray  # kg/s


def hertz_coefficients(delta, y_star, g_star, r_star, m_star, beta):
    """LIGGGHTS ``hertz`` + ``tangential history`` coefficients (docs/physics.md §2).

    S_n = 2 Y* sqrt(R* delta), S_t = 8 G* sqrt(R* delta), k_n = (4/3) Y* sqrt(R* delta),
    k_t = S_t, gamma = -2 sqrt(5/6) beta sqrt(S m*). Zero where delta <= 0.
    """
    root = safe_sqrt(r_star * delta)
    s_n = 2.0 * y_star * root
    s_t = 8.0 * g_star * root
    k_n = (4.0 / 3.0) * y_star * root
    gamma_n = -2.0 * SQRT_FIVE_SIXTHS * beta * safe_sqrt(s_n * m_star)
    gamma_t = -2.0 * SQRT_FIVE_SIXTHS * beta * safe_sqrt(s_t * m_star)
    return HertzCoefficients(k_n, gamma_n, s_t, gamma_t)


def hamaker_sphere_sphere(hamaker, gap, r_i, r_j):
    """Magnitude (N, attractive) of Hamaker's sphere-sphere van der Waals force at gap s > 0.

    F = (A/3) 2 r_i r_j (r_i + r_j + s) / [s^2 (2 r_i + 2 r_j + s)^2]
        * [s (2 r_i + 2 r_j + s) / ((2 r_i + s)(2 r_j + s)) - 1]^2,
    i.e. -dU/dz of Hamaker (1937); -> A R* / (6 s^2) for s << R (Gu, Ozel & Sundaresan 2016).
    The denominator (r_i+r_j+s)^2 - (r_i-r_j)^2 is written as (2r_i+s)(2r_j+s) to avoid
    cancellation.
    """
    two_sum = 2.0 * (r_i + r_j) + gap
    bracket = gap * two_sum / ((2.0 * r_i + gap) * (2.0 * r_j + gap)) - 1.0
    return (
        (hamaker / 3.0) * 2.0 * r_i * r_j * (r_i + r_j + gap) / (gap**2 * two_sum**2) * bracket**2
    )


def hamaker_sphere_wall(hamaker, gap, r_i):
    """Magnitude (N, attractive) of the sphere-flat-wall van der Waals force A r / (6 s^2)."""
    return hamaker * r_i / (6.0 * gap**2)


def cohesion_magnitude(raw_force, hamaker, gap, s_min, s_max, theta, s_shift, s_soft):
    """Saturated, cut-off and (optionally) softened van der Waals magnitude (N, >= 0).

    raw_force(A, s) is one of the Hamaker laws above. Without softening (theta = 1,
    s_shift = 0, s_soft = s_min): F = raw(A, max(s, s_min)) for s < s_max, else 0; every
    overlapping contact (s < 0) gets the saturated value.

    With the Gu et al. softening correction (docs/physics.md §3): F = raw(theta A, s_min)
    for s < s_soft, raw(A, s - s_shift) for s_soft <= s < s_max, where s_shift and s_soft
    are solved by :func:`jaxdpi.dem.softening.softening_gaps`.
    """
    inner = raw_force(theta * hamaker, s_min)
    # Keep the argument of the outer branch >= s_min so neither branch produces inf/NaN
    # (and no NaN gradient leaks through the where).
    outer_gap = jnp.maximum(gap - s_shift, s_min)
    outer = raw_force(hamaker, outer_gap)
    force = jnp.where(gap < s_soft, inner, outer)
    return jnp.where(gap < s_max, force, 0.0)


class ContactResult(NamedTuple):
    """Per-pair contact result, forces and torques on primary particles."""

    force_i: jnp.ndarray  # (P,3) normal + tangential contact force on i
    torque_i: jnp.ndarray  # (P,3) tangential + rolling torque on i
    torque_j: jnp.ndarray  # (P,3) tangential + rolling torque on j
    rolling_torque_i: jnp.ndarray  # (P,3) rolling part of torque_i (j gets minus this)
    xi: jnp.ndarray  # (P,3) updated tangential spring history (m)
    roll: jnp.ndarray  # (P,3) updated rolling spring history (rad), epsd2 only
    normal_force: jnp.ndarray  # (P,) signed Hertz normal force k_n delta - gamma_n v_n (N)


def hertz_mindlin_contact(
    *,
    n,
    delta,
    v_rel,
    omega_i,
    omega_j,
    c_i,
    c_j,
    r_star,
    m_star,
    y_star,
    g_star,
    beta,
    mu_s,
    mu_r,
    xi,
    roll,
    dt,
    rolling_model: str,
    tangential_cap: str = "liggghts",
):
    """Hertz normal + history tangential + rolling resistance for one primary pair each.

    Args:
        n: (P,3) unit normal from j to i. delta: (P,) overlap (m).
        v_rel: (P,3) v_i - v_j (m/s). omega_i, omega_j: (P,3) angular velocities (rad/s).
        c_i, c_j: (P,) distances from the centres to the contact point (m), the lever
            arms of the tangential torque. The callers use c = R - delta/2 for each
            sphere of a pair (the contact point halfway through the overlap) and
            c_i = R_i - delta, c_j = 0 for a wall (the contact point on the wall
            surface, i.e. the centre's distance to the wall).
        r_star, m_star, y_star, g_star, beta: (P,) pair properties.
        mu_s, mu_r: sliding and rolling friction coefficients (scalars or (P,)).
        xi, roll: (P,3) tangential and rolling spring histories.
        dt: time step (s). rolling_model: 'cdt', 'epsd2' or 'none' (static); the
            'epsd2' spring is capped at mu_r F R* with the normal force F of the
            tangential cap's mode (|F_n| for 'liggghts', max(F_n, 0) for 'total').
        tangential_cap: Coulomb limit of the tangential force (static):

            * 'liggghts' (LIGGGHTS ``tangential history``, the authors' code): the trial
              spring -k_t xi alone is compared with mu_s |F_n|, F_n = k_n delta -
              gamma_n v_n the signed damped Hertz force; when it exceeds it the spring is
              rescaled to mu_s |F_n| with no dashpot, otherwise F_t = spring + dashpot.
              So while sticking |F_t| may exceed mu_s |F_n| (several times early in an
              impact, where the dashpot dominates), and at the end of unloading, where
              F_n turns attractive, friction still acts with |F_n|.
            * 'total': the whole trial force -k_t xi - gamma_t v_t is compared with
              mu_s max(F_n, 0), the repulsive part of the elastic + damping Hertz force
              (cohesion is never part of the limit, in either mode: it is added by the
              callers); above it F_t is the trial rescaled to that limit, so
              |F_t| <= mu_s max(F_n, 0) always, as in rigid-body Coulomb friction, and
              no friction acts while the Hertz force is attractive.

            In both modes a sliding contact stores xi = -F_t / k_t, so that the spring
            alone reproduces the capped force (LIGGGHTS' rule; LAMMPS ``granular``
            instead stores the spring that makes spring + dashpot equal the cap). The
            next step's trial then starts from the Coulomb force, and once sliding stops
            the dashpot fades with v_t while the spring holds mu_s F_n.

    Returns:
        ContactResult; everything is zero and the histories reset where delta <= 0.
    """
    touching = delta > 0.0
    coef = hertz_coefficients(delta, y_star, g_star, r_star, m_star, beta)
    v_n = jnp.sum(v_rel * n, axis=-1)
    elastic_n = coef.k_n * delta
    f_normal = jnp.where(touching, elastic_n - coef.gamma_n * v_n, 0.0)
    abs_f_normal = jnp.abs(f_normal)

    # Relative velocity of the surfaces at the contact point. The contact point is at
    # x_i - c_i n = x_j + c_j n, so the surface velocities are v_i - c_i w_i x n and
    # v_j + c_j w_j x n.
    spin = c_i[:, None] * omega_i + c_j[:, None] * omega_j
    v_t = tangential_part(v_rel, n) - jnp.cross(spin, n)

    xi_new = tangential_part(xi, n) + v_t * dt
    spring = -coef.k_t[:, None] * xi_new
    trial = spring - coef.gamma_t[:, None] * v_t
    if tangential_cap == "liggghts":
        spring_mag = safe_norm(spring)
        limit = mu_s * abs_f_normal
        sliding = spring_mag > limit
        # Coulomb: rescale the spring to mu_s |F_n|, no damping; reset xi consistently.
        scale = jnp.where(sliding, limit / jnp.where(spring_mag > 0.0, spring_mag, 1.0), 1.0)
        xi_new = xi_new * scale[:, None]
        f_t = jnp.where(sliding[:, None], spring * scale[:, None], trial)
    elif tangential_cap == "total":
        trial_mag = safe_norm(trial)
        limit = mu_s * jnp.maximum(f_normal, 0.0)
        sliding = trial_mag > limit
        scale = jnp.where(sliding, limit / jnp.where(trial_mag > 0.0, trial_mag, 1.0), 1.0)
        f_t = trial * scale[:, None]
        k_t = jnp.where(coef.k_t > 0.0, coef.k_t, 1.0)
        xi_new = jnp.where(sliding[:, None], -f_t / k_t[:, None], xi_new)
    else:
        raise ValueError(f"tangential_cap must be 'liggghts' or 'total', got {tangential_cap!r}")
    f_t = jnp.where(touching[:, None], f_t, 0.0)
    xi_new = jnp.where(touching[:, None], xi_new, 0.0)

    # Torque of the tangential force about each centre: (x_c - x_i) x F_t.
    torque_t_i = -c_i[:, None] * jnp.cross(n, f_t)
    torque_t_j = -c_j[:, None] * jnp.cross(n, f_t)

    omega_rel_t = tangential_part(omega_i - omega_j, n)
    if rolling_model == "cdt":
        magnitude = mu_r * elastic_n * r_star
        m_roll = -magnitude[:, None] * safe_unit(omega_rel_t)
        roll_new = roll
    elif rolling_model == "epsd2":
        k_r = coef.k_t * r_star**2
        roll_new = tangential_part(roll, n) + omega_rel_t * dt
        trial = -k_r[:, None] * roll_new
        trial_mag = safe_norm(trial)
        # The rolling cap reads the same normal force as the tangential cap: |F_n| in
        # the authors' mode, the repulsive part max(F_n, 0) in 'total' mode (no rolling
        # resistance from a Hertz force turned attractive by the dashpot).
        cap_normal = abs_f_normal if tangential_cap == "liggghts" else jnp.maximum(f_normal, 0.0)
        cap = mu_r * cap_normal * r_star
        r_scale = jnp.where(trial_mag > cap, cap / jnp.where(trial_mag > 0, trial_mag, 1.0), 1.0)
        roll_new = roll_new * r_scale[:, None]
        m_roll = trial * r_scale[:, None]
    elif rolling_model == "none":
        m_roll = jnp.zeros_like(omega_rel_t)
        roll_new = roll
    else:
        raise ValueError(f"rolling_model must be 'cdt', 'epsd2' or 'none', got {rolling_model!r}")
    m_roll = jnp.where(touching[:, None], m_roll, 0.0)
    roll_new = jnp.where(touching[:, None], roll_new, 0.0)

    force_i = f_normal[:, None] * n + f_t
    return ContactResult(
        force_i=force_i,
        torque_i=torque_t_i,
        torque_j=torque_t_j,
        rolling_torque_i=m_roll,
        xi=xi_new,
        roll=roll_new,
        normal_force=f_normal,
    )
