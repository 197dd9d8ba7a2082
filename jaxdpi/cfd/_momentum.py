"""Explicit momentum terms in volume-fraction form (docs/physics.md §5, eq. 1).

For component d at its faces, per unit density:
``∂(ε u_d)/∂t = −∇·(ε u u_d) + ∇·(ε ν_eff (∇u + ∇uᵀ))_d + f_d/ρ``
(the −ε∇p/ρ term is added by the projection). Advection: finite-volume fluxes
with van Leer's limiter and the Lax–Wendroff Courant correction, as jax-cfd's
``advect_van_leer_using_limiters``; diffusion: the full stress divergence with
ν_eff averaged to the edges, so a variable ν_t enters correctly.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxdpi.cfd import _staggered as st
from jaxdpi.cfd._config import GasConfig


def _van_leer(r):
    return (r + jnp.abs(r)) / (1 + jnp.abs(r))


def _limited_flux(q_pad, vel, axis, dt, h, central=False):
    """Fluxes ``vel · q_face`` at the m+1 interfaces of an m-entry array.

    ``q_pad`` is q padded by 2 ghosts each side along ``axis``; ``vel`` holds
    the advecting (ε-weighted) velocity at the interfaces [m/s].
    """
    m = q_pad.shape[axis] - 4
    qm2, qm1, q0, qp1 = (st._take(q_pad, axis, k, k + m + 1) for k in range(4))
    if central:
        return vel * 0.5 * (qm1 + q0)
    pos = vel >= 0
    up = jnp.where(pos, qm1, q0)
    down = jnp.where(pos, q0, qm1)
    upup = jnp.where(pos, qm2, qp1)
    delta = down - up
    # Double-where: r is only used where the downwind jump is non-zero, and the
    # gradient of the discarded branch must not be NaN.
    safe = jnp.abs(delta) > 1e-300
    r = jnp.where(safe, (up - upup) / jnp.where(safe, delta, 1.0), 0.0)
    courant = jnp.abs(vel) * dt / h
    return vel * (up + 0.5 * _van_leer(r) * (1 - courant) * delta)


def advection(config: GasConfig, u, eps, dt):
    """−∇·(ε u u_d) for each component, tuple of face arrays [m/s²]."""
    h = config.spacing
    eps_f = st.faces_of_scalar(config, eps)
    mass = tuple(e * v for e, v in zip(eps_f, u, strict=True))
    out = []
    for d in range(3):
        total = 0.0
        for a in range(3):
            if a == d:
                sides = st.normal_sides(config, d)
                mp = st.pad_face(mass[d], d, sides, 2)
                m = mp.shape[d] - 4
                vel = 0.5 * (st._take(mp, d, 1, m + 2) + st._take(mp, d, 2, m + 3))
                q_pad = st.pad_face(u[d], d, sides, 2)
            else:
                va = st.close_periodic(mass[a], a, config.periodic(a))
                vel = st.to_faces_avg(va, d, st.tangential_sides(config, d))
                q_pad = st.pad_center(u[d], a, st.tangential_sides(config, a), 2)
            flux = _limited_flux(q_pad, vel, a, dt, h, config.advection == "central")
            total = total - st.to_centers_diff(flux, a, False, h)
        out.append(total)
    return tuple(out)


def viscous(config: GasConfig, u, eps, nu_eff):
    """∇·(ε ν_eff (∇u + ∇uᵀ)) for each component, tuple of face arrays [m/s²]."""
    h = config.spacing
    enu = eps * nu_eff
    out = []
    for d in range(3):
        s_dd = st.to_centers_diff(u[d], d, config.periodic(d), h)
        total = st.to_faces_diff(2 * enu * s_dd, d, st.scalar_sides(config, d), h)
        for a in range(3):
            if a == d:
                continue
            s_ad = st.edge_strain(config, u, a, d)
            tau = 2 * st.edge_of_scalar(config, enu, a, d) * s_ad
            total = total + st.to_centers_diff(tau, a, False, h)
        out.append(total)
    return tuple(out)
