"""Time-step advisor: Rayleigh time and Hertz contact duration (docs/physics.md §2)."""

from __future__ import annotations

import warnings

import numpy as np

from jaxdpi import materials as mat

RECOMMENDED_CONTACT_FRACTION = 1.0 / 20.0  # dt <= t_c / 20 recommended
UNSAFE_CONTACT_FRACTION = 1.0 / 10.0  # dt > t_c / 10 resolves a collision in < 10 steps
UNSAFE_RAYLEIGH_FRACTION = 0.5  # dt > t_R / 2 is refused


class UnsafeTimeStepError(ValueError):
    """Raised when a DEM time step cannot resolve the stiffest contact."""


def rayleigh_time(radius, density, young, poisson):
    """Rayleigh wave time t_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766) (s)."""
    shear = young / (2.0 * (1.0 + poisson))
    return np.pi * radius * np.sqrt(density / shear) / (0.1631 * poisson + 0.8766)


def hertz_contact_time(m_star, r_star, y_star, speed):
    """Duration (s) of an elastic Hertz impact, 2.87 (m*^2 / (R* Y*^2 v))^(1/5)."""
    return 2.87 * (m_star**2 / (r_star * y_star**2 * speed)) ** 0.2


def advise(particles, params, max_speed=1.0) -> dict:
    """Characteristic times of the stiffest contact in a system.

    Args:
        particles: concrete Particles. params: concrete DEMParams (unbatched).
        max_speed: largest relative impact speed expected (m/s).

    Returns:
        dict with 'rayleigh_time', 'contact_time' (s, minima over species pairs and walls),
        'recommended_dt' (= t_c/20, capped by t_R/5) and 'max_safe_dt'.
    """
    if not max_speed > 0:
        raise ValueError(f"max_speed must be > 0 m/s, got {max_speed}")
    species = np.asarray(particles.species)
    radius = np.asarray(particles.radius)
    mass = np.asarray(particles.mass)
    young = np.asarray(params.young)
    nu = np.asarray(params.poisson)
    yw, nuw = float(params.young_wall), float(params.poisson_wall)
    t_r, t_c = np.inf, np.inf
    present = [s for s in range(mat.N_SPECIES) if np.any(species == s)]
    for s in present:
        sel = species == s
        k = np.argmin(radius[sel])  # smallest particle of the species
        r, m = radius[sel][k], mass[sel][k]
        density = m / (4.0 / 3.0 * np.pi * r**3)
        t_r = min(t_r, rayleigh_time(r, density, young[s], nu[s]))
        y_wall = float(mat.effective_young(young[s], nu[s], yw, nuw))
        t_c = min(t_c, hertz_contact_time(m, r, y_wall, max_speed))
        for s2 in present:
            sel2 = species == s2
            k2 = np.argmin(radius[sel2])
            r2, m2 = radius[sel2][k2], mass[sel2][k2]
            y_pair = float(mat.effective_young(young[s], nu[s], young[s2], nu[s2]))
            t_c = min(
                t_c, hertz_contact_time(m * m2 / (m + m2), r * r2 / (r + r2), y_pair, max_speed)
            )
    recommended = min(RECOMMENDED_CONTACT_FRACTION * t_c, 0.2 * t_r)
    max_safe = min(UNSAFE_CONTACT_FRACTION * t_c, UNSAFE_RAYLEIGH_FRACTION * t_r)
    return {
        "rayleigh_time": float(t_r),
        "contact_time": float(t_c),
        "recommended_dt": float(recommended),
        "max_safe_dt": float(max_safe),
    }


def check_time_step(dt, particles, params, max_speed=1.0) -> dict:
    """Refuse an unsafe dt (UnsafeTimeStepError giving the safe value); warn if above advice."""
    if not (np.isfinite(dt) and dt > 0):
        raise UnsafeTimeStepError(f"dt (time step) must be a finite number > 0 s, got {dt}")
    info = advise(particles, params, max_speed)
    if dt > info["max_safe_dt"]:
        raise UnsafeTimeStepError(
            f"dt = {dt:.3g} s is unsafe: the stiffest contact lasts t_c = {info['contact_time']:.3g} s "
            f"at {max_speed} m/s and the Rayleigh time is t_R = {info['rayleigh_time']:.3g} s; "
            f"use dt <= {info['max_safe_dt']:.3g} s (recommended {info['recommended_dt']:.3g} s)"
        )
    if dt > info["recommended_dt"]:
        warnings.warn(
            f"dt = {dt:.3g} s is above the recommended {info['recommended_dt']:.3g} s (t_c/20)",
            stacklevel=2,
        )
    return info
