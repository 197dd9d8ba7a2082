"""Finite-volume operators on the staggered (MAC) grid of :mod:`._config`.

jax-cfd's ``GridVariable`` boundary conditions hold their values as Python
floats in static pytree data, so a time-dependent inlet would recompile at
every new value and cannot be differentiated; they also cannot express an inlet
that covers only a disk of a box face. These few array operators therefore
implement the ghost-cell rules directly, with jax-cfd's layout conventions.

Ghost rules per box side (``parity``): ``"periodic"`` wraps, ``"even"`` mirrors
(zero normal gradient), ``"odd"`` mirrors with a sign change (zero value on the
face). All functions are pure and shape-static; h is the cell edge [m].
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxdpi.cfd._config import GasConfig


def _take(x, axis, start, stop):
    idx = [slice(None)] * x.ndim
    idx[axis] = slice(start, stop)
    return x[tuple(idx)]


def pad_center(q, axis: int, sides: tuple[str, str], width: int = 1):
    """Pad a cell-centred array by ``width`` ghost cells on both sides of ``axis``."""
    if sides[0] == "periodic":
        pad = [(0, 0)] * q.ndim
        pad[axis] = (width, width)
        return jnp.pad(q, pad, mode="wrap")
    lo = jnp.flip(_take(q, axis, 0, width), axis)
    hi = jnp.flip(_take(q, axis, q.shape[axis] - width, q.shape[axis]), axis)
    lo = -lo if sides[0] == "odd" else lo
    hi = -hi if sides[1] == "odd" else hi
    return jnp.concatenate([lo, q, hi], axis=axis)


def pad_face(u, axis: int, sides: tuple[str, str], width: int = 2):
    """Pad a face array along its own axis (boundary faces stored).

    ``sides`` entries: ``"periodic"``; ``"fixed"`` (the stored boundary value is
    imposed, ghosts are its odd reflection ``2 u_b − u``); ``"extend"``
    (zero gradient, outlets).
    """
    if sides[0] == "periodic":
        return pad_center(u, axis, sides, width)
    n = u.shape[axis]
    ends = []
    for side, (b0, b1), (r0, r1) in (
        (sides[0], (0, 1), (1, width + 1)),
        (sides[1], (n - 1, n), (n - 1 - width, n - 1)),
    ):
        ub = _take(u, axis, b0, b1)
        if side == "fixed":
            ends.append(2 * ub - jnp.flip(_take(u, axis, r0, r1), axis))
        else:
            ends.append(jnp.concatenate([ub] * width, axis=axis))
    return jnp.concatenate([ends[0], u, ends[1]], axis=axis)


def to_faces_diff(q, axis: int, sides, h: float):
    """∂q/∂x_axis on the faces normal to ``axis`` from cell-centred ``q`` [q/m]."""
    if sides[0] == "periodic":
        return (q - jnp.roll(q, 1, axis)) / h
    p = pad_center(q, axis, sides, 1)
    return (_take(p, axis, 1, None) - _take(p, axis, 0, -1)) / h


def to_faces_avg(q, axis: int, sides):
    """Average of cell-centred ``q`` onto the faces normal to ``axis``."""
    if sides[0] == "periodic":
        return 0.5 * (q + jnp.roll(q, 1, axis))
    p = pad_center(q, axis, sides, 1)
    return 0.5 * (_take(p, axis, 1, None) + _take(p, axis, 0, -1))


def to_centers_diff(u, axis: int, periodic: bool, h: float):
    """∂u/∂x_axis at cell centres from a face array along ``axis`` [u/m]."""
    if periodic:
        return (jnp.roll(u, -1, axis) - u) / h
    return (_take(u, axis, 1, None) - _take(u, axis, 0, -1)) / h


def to_centers_avg(u, axis: int, periodic: bool):
    """Average of a face array along ``axis`` onto cell centres."""
    if periodic:
        return 0.5 * (jnp.roll(u, -1, axis) + u)
    return 0.5 * (_take(u, axis, 1, None) + _take(u, axis, 0, -1))


def close_periodic(x, axis: int, periodic: bool):
    """Append face ``n`` (= face 0) along a periodic axis so faces run 0..n."""
    if not periodic:
        return x
    return jnp.concatenate([x, _take(x, axis, 0, 1)], axis=axis)


# --- boundary-rule tables -------------------------------------------------


def tangential_sides(config: GasConfig, axis: int) -> tuple[str, str]:
    """Ghost parity along ``axis`` of a velocity component tangential to it."""
    return tuple(
        {"periodic": "periodic", "wall": "odd", "outlet": "even"}[k] for k in config.bc[axis]
    )


def normal_sides(config: GasConfig, axis: int) -> tuple[str, str]:
    """Ghost rule along ``axis`` of the velocity component normal to it."""
    return tuple(
        {"periodic": "periodic", "wall": "fixed", "outlet": "extend"}[k] for k in config.bc[axis]
    )


def pressure_sides(config: GasConfig, axis: int) -> tuple[str, str]:
    """Neumann at walls and inlet, Dirichlet p = 0 at outlets."""
    return tuple(
        {"periodic": "periodic", "wall": "even", "outlet": "odd"}[k] for k in config.bc[axis]
    )


def scalar_sides(config: GasConfig, axis: int) -> tuple[str, str]:
    """Zero-gradient ghosts for ε, ν and similar cell fields."""
    return ("periodic",) * 2 if config.periodic(axis) else ("even", "even")


# --- derived operators ----------------------------------------------------


def divergence(config: GasConfig, flux):
    """∇·F at cell centres [F/m] for face fluxes ``flux = (Fx, Fy, Fz)``."""
    h = config.spacing
    return sum(to_centers_diff(flux[d], d, config.periodic(d), h) for d in range(3))


def gradient(config: GasConfig, q, sides_fn=pressure_sides):
    """∇q on faces, tuple of 3 face arrays [q/m]."""
    h = config.spacing
    return tuple(to_faces_diff(q, d, sides_fn(config, d), h) for d in range(3))


def faces_of_scalar(config: GasConfig, q):
    """Cell-centred scalar averaged onto the faces of each velocity component."""
    return tuple(to_faces_avg(q, d, scalar_sides(config, d)) for d in range(3))


def edge_of_scalar(config: GasConfig, q, a: int, d: int):
    """Cell scalar averaged onto the edges where faces ⟂a meet faces ⟂d."""
    qa = close_periodic(to_faces_avg(q, a, scalar_sides(config, a)), a, config.periodic(a))
    return to_faces_avg(qa, d, scalar_sides(config, d))


def edge_strain(config: GasConfig, u, a: int, d: int):
    """S_ad = ½(∂_a u_d + ∂_d u_a) on the a–d edges [1/s].

    Shape: faces along ``a`` and ``d`` (``close_periodic`` applied along ``a``),
    cell centres along the third axis.
    """
    h = config.spacing
    dud_da = to_faces_diff(u[d], a, tangential_sides(config, a), h)
    dua_dd = to_faces_diff(u[a], d, tangential_sides(config, d), h)
    dud_da = close_periodic(dud_da, a, config.periodic(a))
    dua_dd = close_periodic(dua_dd, a, config.periodic(a))
    return 0.5 * (dud_da + dua_dd)


def edge_to_centers(config: GasConfig, e, a: int, d: int):
    """Average an a–d edge array (faces 0..n along ``a``) onto cell centres."""
    ea = _take(e, a, 0, -1) if config.periodic(a) else e
    ea = to_centers_avg(ea, a, config.periodic(a))
    return to_centers_avg(ea, d, config.periodic(d))


def center_strain(config: GasConfig, u):
    """Strain-rate tensor at cell centres, dict ``{(i, j): S_ij}`` for i ≤ j [1/s]."""
    h = config.spacing
    s = {(d, d): to_centers_diff(u[d], d, config.periodic(d), h) for d in range(3)}
    for a, d in ((0, 1), (0, 2), (1, 2)):
        s[(a, d)] = edge_to_centers(config, edge_strain(config, u, a, d), a, d)
    return s


def safe_sqrt(x):
    """sqrt with a finite (zero) gradient at 0 (fluid at rest has |S| = 0)."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


def strain_norm(s):
    """|S| = sqrt(2 S_ij S_ij) from the dict of :func:`center_strain` [1/s]."""
    sq = sum(v**2 if i == j else 2 * v**2 for (i, j), v in s.items())
    return safe_sqrt(2 * sq)


def cell_velocity(config: GasConfig, u):
    """Velocity interpolated to cell centres, tuple of 3 arrays of ``shape`` [m/s]."""
    return tuple(to_centers_avg(u[d], d, config.periodic(d)) for d in range(3))
