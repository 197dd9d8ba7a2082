"""Particles as a struct of arrays."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jaxdpi import materials as mat


class Particles(eqx.Module):
    """State and properties of N spheres (SI units).

    Attributes:
        x: (N,3) positions (m). v: (N,3) velocities (m/s). omega: (N,3) angular velocities
            (rad/s).
        radius: (N,) radius (m) of the *primary* sphere.
        mass: (N,) mass (kg) of one primary sphere.
        weight: (N,) representative weight w: number of primaries a particle stands for
            (1 for carriers, N for representative API). Mass and inertia are multiplied by w;
            pair forces by max(w_i, w_j) (docs/physics.md §4).
        species: (N,) int, 0 = carrier, 1 = API.
        active: (N,) bool; inactive slots are frozen and do not interact.
        pid: (N,) int particle ids (stable across the run).
    """

    x: jnp.ndarray
    v: jnp.ndarray
    omega: jnp.ndarray
    radius: jnp.ndarray
    mass: jnp.ndarray
    weight: jnp.ndarray
    species: jnp.ndarray
    active: jnp.ndarray
    pid: jnp.ndarray

    @property
    def n(self) -> int:
        return self.x.shape[-2]

    @property
    def inertia(self):
        """(N,) moment of inertia of one primary solid sphere, 2/5 m r^2 (kg m^2)."""
        return 0.4 * self.mass * self.radius**2

    @property
    def total_mass(self):
        """(N,) mass of what each particle stands for, m w (kg)."""
        return self.mass * self.weight

    def momentum(self):
        """(3,) total linear momentum sum(m w v) of active particles (kg m/s)."""
        m = jnp.where(self.active, self.total_mass, 0.0)
        return jnp.sum(m[:, None] * self.v, axis=0)


def make_particles(
    x,
    radius,
    density=mat.PAPER_DENSITY,
    species=mat.CARRIER,
    weight=1.0,
    v=None,
    omega=None,
    active=None,
) -> Particles:
    """Build validated :class:`Particles` from host arrays.

    Args:
        x: (N,3) positions (m).
        radius: (N,) or scalar primary radius (m), > 0.
        density: (N,) or scalar density (kg/m^3), > 0.
        species: (N,) or scalar species code (0 carrier, 1 API).
        weight: (N,) or scalar representative weight, >= 1.
        v, omega: (N,3) initial velocities (m/s) and angular velocities (rad/s); zero if None.
        active: (N,) bool; all True if None.

    Raises:
        ValueError: naming the offending parameter, its allowed range and the first index.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"x (positions) must have shape (N, 3), got {x.shape}")
    n = x.shape[0]

    def per_particle(name, value, dtype):
        arr = np.broadcast_to(np.asarray(value, dtype=dtype), (n,)).copy()
        return arr

    radius = per_particle("radius", radius, np.float64)
    density = per_particle("density", density, np.float64)
    species = per_particle("species", species, np.int32)
    weight = per_particle("weight", weight, np.float64)
    v = np.zeros((n, 3)) if v is None else np.asarray(v, dtype=np.float64).reshape(n, 3)
    omega = np.zeros((n, 3)) if omega is None else np.asarray(omega, np.float64).reshape(n, 3)
    active = np.ones(n, bool) if active is None else per_particle("active", active, bool)

    def first_bad(name, mask, allowed, values):
        if np.any(mask):
            k = int(np.argmax(mask))
            raise ValueError(f"{name} must be {allowed}; particle {k} has {values[k]!r}")

    first_bad("radius (m)", ~(radius > 0) | ~np.isfinite(radius), "> 0 m", radius)
    first_bad("density (kg/m^3)", ~(density > 0) | ~np.isfinite(density), "> 0 kg/m^3", density)
    first_bad(
        "species", ~np.isin(species, (mat.CARRIER, mat.API)), "0 (carrier) or 1 (API)", species
    )
    first_bad("weight", ~(weight >= 1) | ~np.isfinite(weight), ">= 1", weight)
    for name, arr in (("x (m)", x), ("v (m/s)", v), ("omega (rad/s)", omega)):
        first_bad(name, ~np.all(np.isfinite(arr), axis=1), "finite", arr)

    mass = 4.0 / 3.0 * np.pi * radius**3 * density
    return Particles(
        x=jnp.asarray(x),
        v=jnp.asarray(v),
        omega=jnp.asarray(omega),
        radius=jnp.asarray(radius),
        mass=jnp.asarray(mass),
        weight=jnp.asarray(weight),
        species=jnp.asarray(species),
        active=jnp.asarray(active),
        pid=jnp.arange(n, dtype=jnp.int32),
    )
