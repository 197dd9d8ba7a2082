"""The screen-haler (docs/physics.md §6) described once, for the gas and the particles.

:class:`ScreenHalerGeometry` is the device: its signed distance φ (< 0 in the gas) gives
the gas its solid indicator (``jaxdpi.cfd``), and :meth:`ScreenHalerGeometry.dem_walls`
gives the DEM the same surface as walls (the interface of :mod:`jaxdpi.dem.walls`:
``distance(x) -> (d, n)``). Lengths in m; x along the horizontal tube (flow in −x),
z up, the tube's floor at z = 0.

The surface is two cylinder patches that meet in one ellipse, plus the inlet disk:

- the tube's lateral surface, axis (y, z) = (0, r), on the gas side of the mitre
  (x + z ≤ length), from the open outlet end x = −outlet_extension to the mitre;
- the riser's lateral surface, axis (x, y) = (length − r, 0), on the riser side of the
  mitre (x + z ≥ length), up to z = riser_top;
- the inlet disk z = riser_top (closed for particles; the gas enters through it).

Because the riser's axis sits at x = length − r, both cylinders cut the mitre plane in
the same ellipse (the edge). Along it the fluid side is convex (the inner corner of the
L, x ≈ 38 mm, z ≈ 7 mm), flat where the cylinders are tangent (y = ±r) and concave
(the outer corner, x ≈ 45 mm, z ≈ 0).

Edge rule (one contact per touching point): a patch reports its *face* distance when
the point's radial projection onto its full cylinder lies inside the patch and the
point is not behind the patch (inside the cylinder, or on the patch's own side of the
mitre). The edge counts only when neither patch reports a face; it is then reported
by the tube wall alone, as the distance to the closest point q of the ellipse, with
normal (p − q)/|p − q|. So at the concave corner a sphere sees both faces (two contacts,
each along its own normal), and across the convex edge it sees the tube face, then the
edge, then the riser face, continuously and never twice. The "not behind" test keeps
the tube's back side (through the thin solid sliver beyond the convex edge) from being
taken for a contact by a point in the riser, and vice versa.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

_SQRT2 = np.sqrt(2.0)


def _xp(*arrays):
    """``jax.numpy`` if any argument is a JAX array (or tracer), else ``numpy``."""
    return jnp if any(isinstance(a, jax.Array) for a in arrays) else np


def _safe_norm(v):
    """|v| over the last axis with a finite (zero) gradient at v = 0."""
    sq = jnp.sum(v * v, axis=-1)
    pos = sq > 0.0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def elbow_sdf(xp, x, y, z, r, length, riser_x):
    """Signed distance φ [m] (< 0 inside) of the L: the tube (radius r, axis (y, z) =
    (0, r)) on the gas side of the mitre x + z = length, joined to the riser (axis
    (x, y) = (riser_x, 0)) on the other side; ``xp`` is numpy or jax.numpy."""
    mitre = (x + z - length) / xp.sqrt(2.0)
    tube = xp.maximum(xp.hypot(y, z - r) - r, mitre)
    riser = xp.maximum(xp.hypot(x - riser_x, y) - r, -mitre)
    return xp.minimum(tube, riser)


# --- the device ------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class DoseCone:
    """A cone standing on the floor: base disk centre (axis_x, axis_y, base_z), lengths in m."""

    axis_x: float
    axis_y: float
    base_z: float
    base_radius: float
    height: float

    @property
    def apex(self):
        """(3,) apex position (m)."""
        return np.array([self.axis_x, self.axis_y, self.base_z + self.height])

    @property
    def volume(self):
        """Cone volume (m^3)."""
        return np.pi * self.base_radius**2 * self.height / 3.0

    def contains(self, x):
        """(N,) bool: points x (N,3) (m) inside the cone (numpy or jax arrays)."""
        xp = _xp(x)
        rho = xp.hypot(x[..., 0] - self.axis_x, x[..., 1] - self.axis_y)
        h = x[..., 2] - self.base_z
        return (h >= 0.0) & (rho <= self.base_radius * (1.0 - h / self.height))


@dataclasses.dataclass(frozen=True)
class ScreenHalerGeometry:
    """The screen-haler L (docs/physics.md §6), lengths in m.

    Horizontal tube along x, outlet plane at x = 0 (flow in −x), closed at
    ``length``; vertical riser of the same diameter with axis at ``riser_x``,
    its top disk at ``riser_top`` above the tube floor (z = 0) is the inlet;
    a 45° mitred elbow (plane x + z = length). The tube is continued by
    ``outlet_extension`` past the outlet plane, like the authors' domain that
    extends 5 mm past the outlet, so the outlet condition sits downstream of
    the plane where the flow leaves the device. ``plug_x`` (gas tests only)
    closes the tube with a solid slab at that x.
    """

    diameter: float = 7e-3
    length: float = 45e-3
    riser_x: float = 41.5e-3
    riser_top: float = 16e-3
    outlet_extension: float = 5e-3
    plug_x: float | None = None

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    @property
    def outlet_x(self) -> float:
        """The device's outlet plane x = 0 (m); the flow leaves in −x."""
        return 0.0

    @property
    def dem_exit_x(self) -> float:
        """End of the DEM domain and sampling region, x = −outlet_extension (m)."""
        return -self.outlet_extension

    def sdf(self, x, y, z):
        """Signed distance φ [m] (< 0 in the gas) at points of any common shape.

        Accepts numpy arrays (the gas set-up; the arithmetic is exactly what the gas
        indicator has always used) or JAX arrays (jit/grad). The tube is unbounded
        towards −x and the riser upwards: the gas box cuts them.
        """
        xp = _xp(x, y, z)
        phi = elbow_sdf(xp, x, y, z, 0.5 * self.diameter, self.length, self.riser_x)
        if self.plug_x is not None:
            phi = xp.maximum(phi, self.diameter / 4 - xp.abs(x - self.plug_x))
        return phi

    def inside(self, x):
        """(N,) bool: points x (N,3) (m) in the device volume, φ < 0 between the DEM
        exit x = −outlet_extension and the inlet disk z = riser_top."""
        phi = self.sdf(x[..., 0], x[..., 1], x[..., 2])
        return (phi < 0.0) & (x[..., 0] >= self.dem_exit_x) & (x[..., 2] <= self.riser_top)

    def pile_cone(self, axis_x=39e-3, base_radius=0.8e-3, height=1e-3) -> DoseCone:
        """The dose cone (docs/physics.md §6): on the floor z = 0 under the riser, axis y = 0.

        The floor is curved across (z = r − sqrt(r² − y²)): at the base's rim
        (|y| = 0.8 mm) it lies 0.09 mm above z = 0, so points of the cone's lowest
        slice are below the tube wall there; the pile set-up keeps particles inside.
        """
        return DoseCone(float(axis_x), 0.0, 0.0, float(base_radius), float(height))

    def box(self, spacing: float, margin_cells: int = 2):
        """(shape, origin) of a box holding the device with ``margin_cells`` of wall."""
        r = 0.5 * self.diameter
        m = margin_cells * spacing
        lo = np.array([-self.outlet_extension, -r - m, -m])
        hi = np.array([max(self.length, self.riser_x + r) + m, r + m, self.riser_top])
        shape = tuple(int(np.ceil(v)) for v in (hi - lo) / spacing)
        # Keep the top face exactly on the inlet plane and the outlet at x_min.
        origin = (lo[0], -0.5 * shape[1] * spacing, self.riser_top - shape[2] * spacing)
        return shape, origin

    def dem_walls(self, cohesive=False, *, newton_steps=12, fast=True):
        """The device's surface as DEM walls: (tube, riser, inlet disk).

        Args:
            cohesive: particle-wall van der Waals on all three walls (static).
            newton_steps: iterations of the closest-point search on the edge ellipse.
            fast: skip the edge search when no point needs it (static; the results are
                the same either way, see :meth:`ScreenHalerWall.distance`). False keeps
                the original always-search path (benchmarks/bench_walls.py compares).
        Returns:
            tuple of three :class:`ScreenHalerWall` (see the module docstring for
            which wall reports which contact).
        Raises:
            ValueError if ``riser_x`` != length − diameter/2 (the two patches would not
            meet in one ellipse) or ``plug_x`` is set (a gas-test feature only).
        """
        r = self.radius
        if not abs(self.riser_x - (self.length - r)) <= 1e-12 * self.length:
            raise ValueError(
                f"riser_x={self.riser_x} m must equal length - diameter/2 = "
                f"{self.length - r} m for the DEM walls (shared edge ellipse)"
            )
        if self.plug_x is not None:
            raise ValueError("plug_x closes the gas tube only; the DEM walls have no plug")
        return tuple(
            ScreenHalerWall(
                part,
                r,
                self.length,
                self.riser_top,
                self.outlet_extension,
                cohesive=cohesive,
                newton_steps=newton_steps,
                fast=fast,
            )
            for part in ("tube", "riser", "inlet")
        )


# --- closest points ------------------------------------------------------------


def _tube_projection(p, r):
    """Tube cylinder (axis along x at (y, z) = (0, r)): signed distance s (N,) (> 0
    inside), unit normal n (N,3) towards the axis, radial projection q (N,3)."""
    rel = p[:, 1:] - jnp.array([0.0, r])
    rho = _safe_norm(rel)
    out = jnp.where(
        (rho > 0.0)[:, None], rel / jnp.where(rho > 0.0, rho, 1.0)[:, None], jnp.array([0.0, -1.0])
    )
    zero = jnp.zeros_like(rho)[:, None]
    q = jnp.concatenate([p[:, :1], jnp.array([0.0, r]) + r * out], axis=1)
    return r - rho, -jnp.concatenate([zero, out], axis=1), q


def _riser_projection(p, r, axis_x):
    """Riser cylinder (vertical axis at (x, y) = (axis_x, 0)): like :func:`_tube_projection`."""
    rel = p[:, :2] - jnp.array([axis_x, 0.0])
    rho = _safe_norm(rel)
    out = jnp.where(
        (rho > 0.0)[:, None], rel / jnp.where(rho > 0.0, rho, 1.0)[:, None], jnp.array([1.0, 0.0])
    )
    zero = jnp.zeros_like(rho)[:, None]
    q = jnp.concatenate([jnp.array([axis_x, 0.0]) + r * out, p[:, 2:]], axis=1)
    return r - rho, -jnp.concatenate([out, zero], axis=1), q


def _mitre(p, length):
    """Signed distance (N,) to the mitre plane x + z = length, > 0 on the riser side."""
    return (p[:, 0] + p[:, 2] - length) / _SQRT2


def edge_closest_point(p, r, length, newton_steps=12):
    """Closest point q (N,3) of the edge ellipse to points p (N,3) (m).

    The ellipse is the tube cylinder (radius r, axis (y, z) = (0, r)) cut by the mitre
    plane x + z = length: q(t) = c + a cos t u + b sin t v with centre
    c = (length − r, 0, r), u = (−1, 0, 1)/√2, v = (0, 1, 0), a = √2 r, b = r. By
    symmetry the search runs in the quadrant of the in-plane coordinates (|X|, |Y|),
    where the stationarity condition g(t) = 0 has g(0) ≤ 0 ≤ g(π/2) and one root for
    points outside the ellipse's evolute: Newton steps from t = atan2(a|Y|, b|X|),
    falling back to bisection of the kept bracket when a step would leave it. (With
    a = √2 b the evolute's cusps reach the minor vertices y = ±r, where the cylinders are
    tangent; the tests compare with brute force there and over the whole device.) q is
    always a point of the ellipse, so |p − q| never understates the distance. Fixed
    iteration count: jit/vmap-safe and differentiable.
    """
    a, b = _SQRT2 * r, r
    c = jnp.array([length - r, 0.0, r])
    u = jnp.array([-1.0, 0.0, 1.0]) / _SQRT2
    v = jnp.array([0.0, 1.0, 0.0])
    rel = p - c
    big_x, big_y = rel @ u, rel @ v
    ax, ay = jnp.abs(big_x), jnp.abs(big_y)
    centre = (ax == 0.0) & (ay == 0.0)  # atan2's gradient is NaN at (0, 0)
    t = jnp.arctan2(a * ay, jnp.where(centre, 1.0, b * ax))
    lo, hi = jnp.zeros_like(t), jnp.full_like(t, 0.5 * np.pi)

    def newton(_, state):
        t, lo, hi = state
        s, co = jnp.sin(t), jnp.cos(t)
        g = (b * b - a * a) * s * co + a * ax * s - b * ay * co
        dg = (b * b - a * a) * (co * co - s * s) + a * ax * co + b * ay * s
        lo, hi = jnp.where(g < 0.0, t, lo), jnp.where(g < 0.0, hi, t)
        ok = dg > 0.0
        step = t - g / jnp.where(ok, dg, 1.0)
        # At convergence g is round-off whose sign XLA may compute differently in two
        # fused uses (the bracket then flips by an ulp): steps within 1e-9 rad of the
        # bracket are Newton's, so a converged t is never bisected away.
        inside = (step >= lo - 1e-9) & (step <= hi + 1e-9)
        return jnp.where(ok & inside, step, 0.5 * (lo + hi)), lo, hi

    t = jax.lax.fori_loop(0, newton_steps, newton, (t, lo, hi))[0]
    cu = jnp.where(big_x < 0.0, -1.0, 1.0) * a * jnp.cos(t)
    cv = jnp.where(big_y < 0.0, -1.0, 1.0) * b * jnp.sin(t)
    return c + cu[:, None] * u + cv[:, None] * v


class ScreenHalerWall(eqx.Module):
    """One part of the screen-haler's surface as a DEM wall (``distance(x) -> (d, n)``).

    ``part`` is ``"tube"`` (its face, and the edge ellipse), ``"riser"`` (its face) or
    ``"inlet"`` (the riser's top disk). Build them with
    :meth:`ScreenHalerGeometry.dem_walls`; the edge rule is in the module docstring.

    Cost: only the tube wall reports the edge, and only for points that see neither
    face. With ``fast`` (the default) it runs the edge search (:func:`edge_closest_point`,
    ``newton_steps`` iterations over every point) only when some point is such an edge
    point (``lax.cond``); otherwise every distance is the tube face's or ``inf`` and the
    search would be masked away, so the distances are the same bits either way, and so
    are the normals wherever d is finite (where d = inf the normal is meaningless: the
    search returns the edge's direction there, the skipped path the tube face's). Under
    ``vmap`` the cond becomes a select and both branches run (correct, not faster).
    ``fast=False`` always searches (the original path, kept for benchmarks). The riser
    and inlet walls compute only their own part.
    """

    radius: jnp.ndarray
    length: jnp.ndarray
    riser_top: jnp.ndarray
    outlet_extension: jnp.ndarray
    part: str = eqx.field(static=True)
    cohesive: bool = eqx.field(static=True, default=False)
    newton_steps: int = eqx.field(static=True, default=12)
    fast: bool = eqx.field(static=True, default=True)

    def __init__(
        self,
        part,
        radius,
        length,
        riser_top,
        outlet_extension,
        cohesive=False,
        newton_steps=12,
        fast=True,
    ):
        if part not in ("tube", "riser", "inlet"):
            raise ValueError(f"part must be 'tube', 'riser' or 'inlet', got {part!r}")
        self.part = part
        self.radius = jnp.asarray(float(radius))
        self.length = jnp.asarray(float(length))
        self.riser_top = jnp.asarray(float(riser_top))
        self.outlet_extension = jnp.asarray(float(outlet_extension))
        self.cohesive = bool(cohesive)
        self.newton_steps = int(newton_steps)
        self.fast = bool(fast)

    def distance(self, x):
        """Distance d (N,) [m] from this wall to points x (N,3) on the gas side (``inf``
        where this wall reports no contact; < 0 behind it) and unit normal n (N,3)
        from the wall towards the point."""
        if self.part == "inlet":
            return self._inlet(x)
        if self.part == "riser":
            s_r, n_r, face_r = self._riser_face(x)
            return jnp.where(face_r, s_r, jnp.inf), n_r
        s_t, n_t, face_t = self._tube_face(x)
        edge = ~face_t & ~self._riser_face(x)[2] & self._within(x)
        if not self.fast:
            return self._tube_or_edge(x, s_t, n_t, face_t, edge)
        # No point on the edge: d is the face's or inf and the search is masked away.
        return jax.lax.cond(
            jnp.any(edge),
            lambda wall, *args: wall._tube_or_edge(*args),
            lambda wall, x, s_t, n_t, face_t, edge: (jnp.where(face_t, s_t, jnp.inf), n_t),
            self,
            x,
            s_t,
            n_t,
            face_t,
            edge,
        )

    def _tube_or_edge(self, x, s_t, n_t, face_t, edge):
        """The tube wall's (d, n): its face where ``face_t``, else the edge where ``edge``
        (no face counts), else no contact."""
        q = edge_closest_point(x, self.radius, self.length, self.newton_steps)
        dist = _safe_norm(x - q)
        n_e = (x - q) / jnp.where(dist > 0.0, dist, 1.0)[:, None]
        # A centre that has crossed into the solid beyond the convex edge: negative
        # distance, normal back towards the gas (the contact law then pushes it out).
        sign = jnp.where(self._sdf(x) > 0.0, -1.0, 1.0)
        d = jnp.where(face_t, s_t, jnp.where(edge, sign * dist, jnp.inf))
        return d, jnp.where(face_t[:, None], n_t, sign[:, None] * n_e)

    def _within(self, x):
        """Between the open outlet end and the inlet disk."""
        return (x[:, 0] >= -self.outlet_extension) & (x[:, 2] <= self.riser_top)

    def _sdf(self, x):
        r = self.radius
        return elbow_sdf(jnp, x[:, 0], x[:, 1], x[:, 2], r, self.length, self.length - r)

    def _tube_face(self, x):
        """Tube face distance, normal and whether the face counts (edge rule)."""
        s_t, n_t, q_t = _tube_projection(x, self.radius)
        m = _mitre(x, self.length)
        face_t = (_mitre(q_t, self.length) <= 0.0) & ((s_t >= 0.0) | (m <= 0.0))
        return s_t, n_t, face_t & (x[:, 0] >= -self.outlet_extension)

    def _riser_face(self, x):
        """Riser face distance, normal and whether the face counts (edge rule)."""
        s_r, n_r, q_r = _riser_projection(x, self.radius, self.length - self.radius)
        m = _mitre(x, self.length)
        face_r = (_mitre(q_r, self.length) >= 0.0) & ((s_r >= 0.0) | (m >= 0.0))
        return s_r, n_r, face_r & (x[:, 2] <= self.riser_top)

    def _inlet(self, x):
        centre = jnp.stack([self.length - self.radius, 0.0, self.riser_top])
        radial = _safe_norm(x[:, :2] - centre[:2])
        d = jnp.where(radial <= self.radius, self.riser_top - x[:, 2], jnp.inf)
        return d, jnp.broadcast_to(jnp.array([0.0, 0.0, -1.0]), x.shape)
