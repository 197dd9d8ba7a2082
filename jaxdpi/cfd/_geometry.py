"""Geometry on the staggered grid: signed distances and smooth solid indicators.

Solids are described by a signed distance φ(x) [m] (φ < 0 in the gas). The
indicator χ = H(φ/h) uses a linear ramp over one cell (χ = ½ on the wall),
the solid volume fraction of a cell cut by a plane parallel to a face; it is
evaluated where each velocity component lives, so the penalisation acts on
the face velocities directly. All of this is host-side set-up (numpy).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxdpi.cfd._config import GasConfig
from jaxdpi.geometry import ScreenHalerGeometry


def smooth_indicator(phi, h):
    """Solid fraction χ ∈ [0, 1] from the signed distance φ [m], ramp width h."""
    return np.clip(0.5 + phi / h, 0.0, 1.0)


def face_coords(config: GasConfig, d: int | None):
    """Meshgrid (x, y, z) [m] of velocity-component-``d`` faces (``None``: centres)."""
    h = config.spacing
    axes = []
    for a in range(3):
        n = config.shape[a]
        if a == d:
            idx = np.arange(config.face_shape(d)[a], dtype=float)
        else:
            idx = np.arange(n, dtype=float) + 0.5
        axes.append(config.origin[a] + idx * h)
    return np.meshgrid(*axes, indexing="ij")


def indicators(config: GasConfig, sdf):
    """(χ on the 3 face sets, χ at cell centres) for the signed distance ``sdf``."""
    h = config.spacing
    chi = tuple(smooth_indicator(sdf(*face_coords(config, d)), h) for d in range(3))
    chi_c = smooth_indicator(sdf(*face_coords(config, None)), h)
    return chi, chi_c


def inlet_profile(config: GasConfig, sdf):
    """Open fraction of the inlet box face (singleton along the inlet axis)."""
    if config.inlet is None:
        return np.zeros((1, 1, 1))
    axis, side = config.inlet
    coords = face_coords(config, axis)
    index = 0 if side == 0 else config.shape[axis]
    take = [slice(None)] * 3
    take[axis] = slice(index, index + 1)
    phi = sdf(*(c[tuple(take)] for c in coords))
    return 1.0 - smooth_indicator(phi, config.spacing)


# --- straight pipe -------------------------------------------------------


def pipe_sdf(radius, y0, z0):
    """Signed distance of a round pipe along x with axis (y0, z0) [m]."""

    def sdf(x, y, z):
        return np.hypot(y - y0, z - z0) - radius

    return sdf


@dataclasses.dataclass(frozen=True)
class StraightPipe:
    """A straight round pipe along x with an inlet and an outlet, lengths in m.

    The pipe's axis is the line y = z = 0; its inlet disk lies on the box face
    x = 0 and its outlet on the box face x = ``length`` (validation case:
    Hagen–Poiseuille flow behind a uniform-velocity inlet).
    """

    diameter: float = 1.0
    length: float = 10.0

    def sdf(self, x, y, z):
        """Signed distance [m] (< 0 in the gas) at points of any common shape."""
        return np.hypot(y, z) - 0.5 * self.diameter + 0.0 * x

    def box(self, spacing: float, margin_cells: int = 2):
        """(shape, origin) of the box: ``length`` along x, the pipe plus
        ``margin_cells`` of solid on each side across (the cell count across is
        rounded up to an even number so that the axis falls on cell faces)."""
        n_len = int(round(self.length / spacing))
        n_across = int(np.ceil(self.diameter / spacing - 1e-9)) + 2 * margin_cells
        n_across += n_across % 2
        half = 0.5 * n_across * spacing
        return (n_len, n_across, n_across), (0.0, -half, -half)


# --- screen-haler (docs/physics.md §6) ---------------------------------------


# The device itself is described once, in jaxdpi.geometry, for the gas and the DEM.
ScreenHaler = ScreenHalerGeometry


# --- round pipe along the lattice diagonal (periodic cube) ---------------


def diagonal_pipe_sdf(radius, box_length, centre):
    """Signed distance [m] of a round pipe along (1, 1, 1)/√3 through ``centre``
    in a periodic cube of edge ``box_length``: distance to the nearest periodic
    image of the axis, minus the radius (validation of flow oblique to the grid)."""
    e = np.ones(3) / np.sqrt(3.0)
    c = np.asarray(centre, dtype=float)

    def sdf(x, y, z):
        w = np.stack([x - c[0], y - c[1], z - c[2]], axis=-1)
        best = np.full(w.shape[:-1], np.inf)
        for k in np.ndindex(3, 3, 3):
            v = w - (np.array(k) - 1) * box_length
            perp = v - (v @ e)[..., None] * e
            best = np.minimum(best, np.linalg.norm(perp, axis=-1))
        return best - radius

    return sdf
