"""Walls as signed-distance objects.

Every wall implements ``distance(x) -> (d, n)``: for positions x (N,3) it returns the
distance d (N,) from the wall surface to each point on the wall's fluid side (``inf``
where the point is outside the wall's extent, so no contact is possible) and the unit
normal n (N,3) pointing from the wall towards the point. Any geometry that can answer
this plugs into the DEM (see :func:`jaxdpi.dem.interactions.wall_forces`).

Each wall carries its own static ``cohesive`` switch (particle-wall van der Waals on/off;
paper: off by default, on in section 3.4).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem.forces import safe_norm


def _unit(v, name):
    v = np.asarray(v, dtype=np.float64)
    norm = np.linalg.norm(v)
    if v.shape != (3,) or not norm > 0:
        raise ValueError(f"{name} must be a non-zero 3-vector, got {v!r}")
    return jnp.asarray(v / norm)


class PlaneWall(eqx.Module):
    """Infinite plane through ``point`` with unit ``normal`` pointing into the domain."""

    point: jnp.ndarray
    normal: jnp.ndarray
    cohesive: bool = eqx.field(static=True, default=False)

    def __init__(self, point, normal, cohesive=False):
        self.point = jnp.asarray(np.asarray(point, dtype=np.float64))
        self.normal = _unit(normal, "normal")
        self.cohesive = bool(cohesive)

    def distance(self, x):
        d = jnp.sum((x - self.point) * self.normal, axis=-1)
        return d, jnp.broadcast_to(self.normal, x.shape)


class DiskWall(eqx.Module):
    """A plane disk (an end cap) of ``radius`` centred at ``centre``, facing ``normal``.

    Contacts exist only for points whose projection falls inside the disk.
    """

    centre: jnp.ndarray
    normal: jnp.ndarray
    radius: jnp.ndarray
    cohesive: bool = eqx.field(static=True, default=False)

    def __init__(self, centre, normal, radius, cohesive=False):
        if not radius > 0:
            raise ValueError(f"radius (disk wall, m) must be > 0, got {radius}")
        self.centre = jnp.asarray(np.asarray(centre, dtype=np.float64))
        self.normal = _unit(normal, "normal")
        self.radius = jnp.asarray(float(radius))
        self.cohesive = bool(cohesive)

    def distance(self, x):
        rel = x - self.centre
        d = jnp.sum(rel * self.normal, axis=-1)
        radial = safe_norm(rel - d[:, None] * self.normal)
        d = jnp.where(radial <= self.radius, d, jnp.inf)
        return d, jnp.broadcast_to(self.normal, x.shape)


class CylinderWall(eqx.Module):
    """Inside of the lateral surface of a finite round tube.

    The axis starts at ``origin`` and runs along unit ``axis`` for ``length`` metres; the
    particles live inside (distance to the wall = radius - distance to the axis). Points
    whose axial coordinate is outside [0, length] see no wall. Add :class:`DiskWall` caps
    for closed ends.
    """

    origin: jnp.ndarray
    axis: jnp.ndarray
    radius: jnp.ndarray
    length: jnp.ndarray
    cohesive: bool = eqx.field(static=True, default=False)

    def __init__(self, origin, axis, radius, length, cohesive=False):
        if not radius > 0:
            raise ValueError(f"radius (cylinder wall, m) must be > 0, got {radius}")
        if not length > 0:
            raise ValueError(f"length (cylinder wall, m) must be > 0, got {length}")
        self.origin = jnp.asarray(np.asarray(origin, dtype=np.float64))
        self.axis = _unit(axis, "axis")
        self.radius = jnp.asarray(float(radius))
        self.length = jnp.asarray(float(length))
        self.cohesive = bool(cohesive)

    def distance(self, x):
        rel = x - self.origin
        a = jnp.sum(rel * self.axis, axis=-1)
        radial_vec = rel - a[:, None] * self.axis
        rho = safe_norm(radial_vec)
        outward = radial_vec / jnp.where(rho > 0, rho, 1.0)[:, None]
        d = self.radius - rho
        d = jnp.where((a >= 0.0) & (a <= self.length), d, jnp.inf)
        return d, -outward


def box_walls(lower, upper, cohesive=False):
    """Six inward-facing planes of the axis-aligned box [lower, upper] (m)."""
    lower = np.asarray(lower, float)
    upper = np.asarray(upper, float)
    walls = []
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        walls.append(PlaneWall(lower, e, cohesive))
        walls.append(PlaneWall(upper, -e, cohesive))
    return tuple(walls)
