"""Particle volume onto the gas grid: CFDEMcoupling's ``divided`` 29-point scheme.

Each sphere of radius R is split into 29 equal volumes (Radl et al., 2015, as in
CFDEMcoupling's ``divided`` void-fraction model, docs/physics.md §5): its centre plus two
shells of 14 points at radii 0.6276 R and 0.9085 R — 8 points at polar angles π/4, 3π/4
and azimuths π/4, 3π/4, 5π/4, 7π/4, and 6 on the ±x, ±y, ±z axes. Each point puts
V/29 into the cell that holds it, so a sphere well inside a cell puts all its volume
there and the deposited volume is exactly Σ V (tested). V is the volume a particle
stands for: w × the primary volume for a representative API, the parcel's own volume
for a Discrete Parcel Method parcel.

The gas volume fraction is ε = 1 − (deposited volume)/h³, clipped below at ``eps_min``
(authors: 0.3). The cell volume is the whole cubic cell, also in cells the wall cuts
(the penalised grid does not know the fluid part of a cut cell; the authors' body-fitted
mesh did): ε is underestimated there by the solid fraction of the cut.

The pressure-gradient force on a particle, −V ∇p, is evaluated on the same 29 points
(V/29 times the cell-centred gradient of the cell each point falls in). With that
choice Σ_p V_p ∇p@p equals Σ_faces (1 − ε_f) ∂_f p h³ exactly (ε_f the face average that
the gas uses, no clipping), the discrete counterpart of ∫(1 − ε)∇p: the mixture
momentum then balances to round-off (:mod:`jaxdpi.coupling.step`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.cfd import _staggered as st
from jaxdpi.cfd._config import GasConfig

SHELL_RADII = (0.6276, 0.9085)  # fractions of R (CFDEMcoupling ``divided``)
N_POINTS = 29


def divided_offsets() -> np.ndarray:
    """(29, 3) offsets of the 29 points from the centre, in units of the radius."""
    s = 1.0 / np.sqrt(2.0)
    diag = [
        (np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t))
        for t in (np.pi / 4, 3 * np.pi / 4)
        for p in (np.pi / 4, 3 * np.pi / 4, 5 * np.pi / 4, 7 * np.pi / 4)
    ]
    axes = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
    shell = np.array(diag + axes, dtype=np.float64)
    assert np.allclose(np.abs(shell[:8]), [0.5, 0.5, s])
    return np.concatenate([np.zeros((1, 3))] + [a * shell for a in SHELL_RADII])


def point_cells(config: GasConfig, x, radius):
    """(N, 29) flat index of the cell holding each of the 29 points of each sphere.

    Args:
      x: (N, 3) centres [m]; radius: (N,) radii [m] of the spheres whose volume is mapped.
    Points outside a non-periodic box are put into the nearest boundary cell (volume is
    never lost); along periodic axes they wrap.
    """
    pts = x[:, None, :] + jnp.asarray(divided_offsets())[None] * radius[:, None, None]
    flat = jnp.zeros(pts.shape[:2], jnp.int32)
    for a in range(3):
        n = config.shape[a]
        i = jnp.floor((pts[..., a] - config.origin[a]) / config.spacing).astype(jnp.int32)
        i = jnp.mod(i, n) if config.periodic(a) else jnp.clip(i, 0, n - 1)
        flat = flat * n + i
    return flat


def solid_volume(config: GasConfig, cells, volume):
    """Solid volume [m³] per cell (``config.shape``) from :func:`point_cells` and (N,) V [m³]."""
    share = jnp.broadcast_to((volume / N_POINTS)[:, None], cells.shape)
    flat = jax.ops.segment_sum(
        share.reshape(-1), cells.reshape(-1), num_segments=int(np.prod(config.shape))
    )
    return flat.reshape(config.shape)


def void_fraction(config: GasConfig, cells, volume, eps_min):
    """Gas volume fraction ε per cell, clipped to [eps_min, 1]."""
    eps = 1.0 - solid_volume(config, cells, volume) / config.spacing**3
    return jnp.clip(eps, eps_min, 1.0)


def cell_pressure_gradient(config: GasConfig, p):
    """(3, nx, ny, nz) cell-centred ∇p [Pa/m]: the mean of the two face gradients."""
    grad = st.gradient(config, p, st.pressure_sides)
    return jnp.stack([st.to_centers_avg(g, d, config.periodic(d)) for d, g in enumerate(grad)])


def pressure_force(config: GasConfig, p, cells, volume):
    """(N, 3) pressure-gradient force −V ∇p [N], ∇p taken on the 29 points' cells."""
    grad = cell_pressure_gradient(config, p).reshape(3, -1)
    g = grad[:, cells]  # (3, N, 29)
    return -(volume / N_POINTS)[:, None] * jnp.sum(g, axis=-1).T
