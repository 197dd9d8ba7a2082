"""Drag laws behind one interface: the drag force on one primary sphere.

Every law here gives the dimensionless drag ``F̂(Re, ε) = F / (3π μ d u_r)`` — the force
normalised by Stokes' drag on an isolated sphere at the same slip velocity u_r = u − v —
so that the force on one primary of diameter d is ``F = β u_r`` with the drag coefficient

    β = 3π ρ_f ν_f d F̂(Re, ε)   [kg/s],     Re = ε d |u_r| / ν_f .

Every law tends to Stokes' drag (F̂ → 1, Dallavalle's Di Felice: 0.96) for a lone sphere
creeping through gas (ε → 1, Re → 0); that is tested. The representative particle
approach multiplies the primary force by the number of primaries a particle stands for
(:mod:`jaxdpi.coupling.step`).

Laws (``DRAG_LAWS``):

* ``"wen_yu"`` — the authors' choice (Wen & Yu 1966, as in CFDEMcoupling's
  ``WenYuDrag`` and the authors' ``WenYuRepresentativeDrag``, docs/physics.md §5):
  C_D = 24/Re (1 + 0.15 Re^0.687) ε^−1.65 for Re < 1000, 0.44 ε^−1.65 above,
  F = (π/8) d² ρ_f C_D |u_r| u_r, hence F̂ = (1 + 0.15 Re^0.687) ε^−2.65 (Re < 1000),
  (0.44/24) Re ε^−2.65 above.
* ``"di_felice"`` — Di Felice, Int. J. Multiphase Flow 20 (1994) 153, with Dallavalle's
  C_D = (0.63 + 4.8/√Re)² and χ = 3.7 − 0.65 exp(−(1.5 − log10 Re)²/2):
  F = (π/8) d² ρ_f C_D ε^(2−χ) |u_r| u_r, so F̂ = C_D Re ε^(1−χ) / 24.
* ``"beetstra"`` — Beetstra, van der Hoef & Kuipers, AIChE J. 53 (2007) 489, with
  φ = 1 − ε: F_B = 10φ/ε² + ε²(1 + 1.5√φ) + 0.413 Re/(24 ε²) (1/ε + 3εφ + 8.4 Re^−0.343)
  / (1 + 10^(3φ) Re^(−(1+4φ)/2)); their force is 3π μ d ε u_r F_B, so F̂ = ε F_B.
* ``"koch_hill"`` — Koch & Hill, Annu. Rev. Fluid Mech. 33 (2001) 619 (fit of Hill, Koch
  & Ladd 2001): F0 = (1 + 3√(φ/2) + (135/64) φ ln φ + 16.14 φ)/(1 + 0.681 φ − 8.48 φ²
  + 8.16 φ³) for φ < 0.4, 10 φ/ε³ above; F3 = 0.0673 + 0.212 φ + 0.0232/ε⁵;
  F_KH = F0 + ½ F3 Re_r with the radius-based Re_r = Re/2; F̂ = ε F_KH (same
  normalisation as Beetstra).

The Wen–Yu law is what the paper used; the others are offered for comparison and are
tested only for their dilute Stokes limit and their finiteness, not validated further.
"""

from __future__ import annotations

import jax.numpy as jnp

_RE_FLOOR = 1e-12  # keeps Re-powers and logs finite (and differentiable) at zero slip


def _safe_re(re):
    return jnp.maximum(re, _RE_FLOOR)


def wen_yu(re, eps):
    """Wen–Yu F̂(Re, ε) (dimensionless)."""
    re_s = _safe_re(re)
    low = 1.0 + 0.15 * re_s**0.687
    high = (0.44 / 24.0) * re_s
    return jnp.where(re < 1000.0, low, high) * eps ** (-2.65)


def di_felice(re, eps):
    """Di Felice F̂(Re, ε) with Dallavalle's C_D (dimensionless)."""
    re_s = _safe_re(re)
    cd_re = (0.63 * jnp.sqrt(re_s) + 4.8) ** 2  # C_D · Re, finite at Re → 0
    chi = 3.7 - 0.65 * jnp.exp(-0.5 * (1.5 - jnp.log10(re_s)) ** 2)
    return cd_re / 24.0 * eps ** (1.0 - chi)


def beetstra(re, eps):
    """Beetstra et al. (2007) F̂(Re, ε) = ε F_B (dimensionless)."""
    re_s = _safe_re(re)
    phi = jnp.clip(1.0 - eps, 0.0, 1.0)
    f = (
        10.0 * phi / eps**2
        + eps**2 * (1.0 + 1.5 * jnp.sqrt(phi + 1e-300))
        + 0.413
        * re_s
        / (24.0 * eps**2)
        * (1.0 / eps + 3.0 * eps * phi + 8.4 * re_s ** (-0.343))
        / (1.0 + 10.0 ** (3.0 * phi) * re_s ** (-(1.0 + 4.0 * phi) / 2.0))
    )
    return eps * f


def koch_hill(re, eps):
    """Koch–Hill F̂(Re, ε) = ε F_KH (dimensionless)."""
    phi = jnp.clip(1.0 - eps, 0.0, 1.0)
    phi_s = jnp.maximum(phi, 1e-300)  # φ ln φ → 0 at φ = 0, with a finite gradient
    dilute = (
        1.0 + 3.0 * jnp.sqrt(phi_s / 2.0) + 135.0 / 64.0 * phi_s * jnp.log(phi_s) + 16.14 * phi
    ) / (1.0 + 0.681 * phi - 8.48 * phi**2 + 8.16 * phi**3)
    f0 = jnp.where(phi < 0.4, dilute, 10.0 * phi / eps**3)
    f3 = 0.0673 + 0.212 * phi + 0.0232 / eps**5
    return eps * (f0 + 0.5 * f3 * (0.5 * re))


DRAG_LAWS = {"wen_yu": wen_yu, "di_felice": di_felice, "beetstra": beetstra, "koch_hill": koch_hill}


def check_drag_law(name: str) -> str:
    """Validate a drag-law name on the host; returns it."""
    if name not in DRAG_LAWS:
        raise ValueError(f"drag_law must be one of {sorted(DRAG_LAWS)}, got {name!r}")
    return name


def slip_speed(u_rel):
    """|u_r| (N,) with a gradient that stays finite at zero slip."""
    return jnp.sqrt(jnp.sum(u_rel**2, axis=-1) + 1e-300)


def drag_coefficient(law: str, diameter, eps, u_rel, rho_f, nu_f):
    """β [kg/s] of one primary sphere: F = β (u − v).

    Args:
      law: a key of :data:`DRAG_LAWS` (static).
      diameter: (N,) primary diameter d [m]. eps: (N,) gas volume fraction at the particle.
      u_rel: (N, 3) slip velocity u − v [m/s]. rho_f [kg/m³], nu_f [m²/s]: gas.
    Returns:
      (N,) β [kg/s].
    """
    re = eps * diameter * slip_speed(u_rel) / nu_f
    return 3.0 * jnp.pi * rho_f * nu_f * diameter * DRAG_LAWS[law](re, eps)
