"""Gas fields at particle positions, and the exact transpose: particle quantities onto the grid.

The gas lives on the staggered (MAC) grid of :mod:`jaxdpi.cfd._config`: velocity
component d on the faces normal to axis d (nodes ``origin_d + i h`` along d, cell
centres ``origin_a + (i + ½) h`` along the other axes), scalars (ε, p) at cell centres.
A quantity is sampled at a particle centre by **trilinear interpolation** on the nodes
of its own lattice: second-order accurate for smooth fields, weights in [0, 1] that sum
to 1, continuous (piecewise linear) in the particle position, so ``grad`` through it is
defined everywhere.

:func:`deposit` is the transpose of :func:`sample` with the same 8 nodes and weights:
``Σ_nodes deposit(v) = Σ_p v_p`` to round-off, and ``⟨deposit(v), f⟩ = ⟨v, sample(f)⟩``.
Depositing the reaction of the particle force this way is what makes the momentum
exchange exact (:mod:`jaxdpi.coupling.step`).

Beyond the last node of a non-periodic axis the stencil is clamped (the boundary value
is extended); along a periodic axis it wraps.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxdpi.cfd._config import GasConfig

CENTRES = None  # the lattice of cell-centred scalars (ε, p)


class Stencil(NamedTuple):
    """Eight lattice nodes around each point: flat indices (N, 8) int and weights (N, 8)."""

    index: jnp.ndarray
    weight: jnp.ndarray
    shape: tuple


def lattice_shape(config: GasConfig, component: int | None):
    """Array shape of a field on ``component``'s faces (``None``: cell centres)."""
    return config.shape if component is None else config.face_shape(component)


INTERPOLATIONS = ("cell", "trilinear")


def stencil(config: GasConfig, component: int | None, x, kind: str = "trilinear") -> Stencil:
    """Stencil of the lattice of ``component`` (0, 1, 2 faces; ``None`` centres).

    Args:
      x: (N, 3) positions [m].
      kind: ``"trilinear"`` (8 nodes around the point) or ``"cell"``: the value of the
        cell holding the point (CFDEMcoupling without ``interpolation``): for a
        scalar the cell's own value, for a velocity component the mean of the cell's two
        faces normal to it. Both are linear maps whose weights sum to 1, so
        :func:`deposit` is their exact transpose.
    """
    shape = lattice_shape(config, component)
    h = config.spacing
    idx_lo, frac = [], []
    for a in range(3):
        offset = 0.0 if a == component else 0.5
        if kind == "cell":
            # The holding cell: its index, and weights ½-½ over its two faces along the
            # component's own axis (0 along the others: one node).
            i0 = jnp.floor((x[:, a] - config.origin[a]) / h)
            f = jnp.full_like(i0, 0.5 if a == component else 0.0)
        else:
            s = (x[:, a] - config.origin[a]) / h - offset
            i0 = jnp.floor(s)
            f = s - i0
        i0 = i0.astype(jnp.int32)
        n = shape[a]
        if config.periodic(a):
            i0 = jnp.mod(i0, n)
            i1 = jnp.mod(i0 + 1, n)
        else:
            # Clamp: outside the node range the nearest boundary value is used.
            below, above = i0 < 0, i0 > n - 2
            f = jnp.where(below, 0.0, jnp.where(above, 1.0, f))
            i0 = jnp.clip(i0, 0, n - 2)
            i1 = i0 + 1
        idx_lo.append((i0, i1))
        frac.append(f)
    index, weight = [], []
    for cx in (0, 1):
        for cy in (0, 1):
            for cz in (0, 1):
                ii = (idx_lo[0][cx], idx_lo[1][cy], idx_lo[2][cz])
                w = (
                    (frac[0] if cx else 1.0 - frac[0])
                    * (frac[1] if cy else 1.0 - frac[1])
                    * (frac[2] if cz else 1.0 - frac[2])
                )
                index.append((ii[0] * shape[1] + ii[1]) * shape[2] + ii[2])
                weight.append(w)
    return Stencil(jnp.stack(index, -1), jnp.stack(weight, -1), tuple(shape))


def sample(st: Stencil, field):
    """Interpolated ``field`` (of ``st.shape``) at the stencil's points: (N,)."""
    return jnp.sum(field.reshape(-1)[st.index] * st.weight, axis=-1)


def deposit(st: Stencil, values):
    """Transpose of :func:`sample`: (N,) point values spread onto the lattice (``st.shape``)."""
    flat = jax.ops.segment_sum(
        (st.weight * values[:, None]).reshape(-1),
        st.index.reshape(-1),
        num_segments=st.shape[0] * st.shape[1] * st.shape[2],
    )
    return flat.reshape(st.shape)


def velocity_stencils(config: GasConfig, x, kind: str = "trilinear"):
    """The three face stencils of the velocity components at positions x (N, 3)."""
    return tuple(stencil(config, d, x, kind) for d in range(3))


def gas_velocity(stencils, u):
    """(N, 3) gas velocity [m/s] at the particles from face velocities ``u`` (3 arrays)."""
    return jnp.stack([sample(s, c) for s, c in zip(stencils, u, strict=True)], axis=-1)


def deposit_vector(stencils, values):
    """(N, 3) particle vectors onto the three face lattices (transpose of :func:`gas_velocity`)."""
    return tuple(deposit(s, values[:, d]) for d, s in enumerate(stencils))
