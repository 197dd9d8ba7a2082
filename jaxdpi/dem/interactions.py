"""Forces and torques on all particles: pair lists, walls and gravity.

This is where the representative particle approach lives (docs/physics.md §4): every
pair force is computed for one *primary* pair and multiplied by max(w_i, w_j); the
same force acts on both partners (Newton's third law, so momentum is conserved
exactly); wall forces are multiplied by the particle's w; gravity acts on m w.
"""

from __future__ import annotations

import os
from functools import partial
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi import materials as mat
from jaxdpi.dem.forces import (
    SQRT_FIVE_SIXTHS,
    cohesion_magnitude,
    hamaker_sphere_sphere,
    hamaker_sphere_wall,
    hertz_mindlin_contact,
)
from jaxdpi.dem.neighbors import PairList
from jaxdpi.dem.params import PAIR_KERNELS, DEMConfig, DEMParams
from jaxdpi.dem.particles import Particles


class ForceResult(NamedTuple):
    force: jnp.ndarray  # (N,3) N
    torque: jnp.ndarray  # (N,3) N m
    pair_lists: tuple  # PairLists with updated histories
    wall_lists: tuple  # WallLists with updated histories


def species_pair_table(params: DEMParams):
    """(2,2) tables of Y* and G* for species pairs (Pa)."""
    y, nu = params.young, params.poisson
    y_star = mat.effective_young(y[:, None], nu[:, None], y[None, :], nu[None, :])
    g_star = mat.effective_shear(y[:, None], nu[:, None], y[None, :], nu[None, :])
    return y_star, g_star


def _segment_sum(values, idx, n, sorted_):
    # Out-of-range idx (the empty-slot sentinel n) is dropped by segment_sum.
    return jax.ops.segment_sum(values, idx, num_segments=n, indices_are_sorted=sorted_)


def _pair_terms(
    params: DEMParams, config: DEMConfig, p: Particles, pl: PairList, i, j, xi, roll, dt
):
    """Per-pair force on i (P,3), torques on i and j (P,3) and new histories (P,3).

    Everything is already multiplied by the representative weight max(w_i, w_j).
    """
    n = p.x.shape[0]
    valid = i < n
    dx = p.x[i] - p.x[j]
    dist2 = jnp.sum(dx * dx, axis=-1)
    dist = jnp.sqrt(jnp.where(valid, dist2, 1.0))  # empty slots: i = j (clamped gather)
    nrm = dx / dist[:, None]
    r_i, r_j = p.radius[i], p.radius[j]
    gap = dist - r_i - r_j
    delta = -gap
    r_star = r_i * r_j / (r_i + r_j)
    m_i, m_j = p.mass[i], p.mass[j]
    m_star = m_i * m_j / (m_i + m_j)
    # Every pair of a list has the same species pair, hence scalar Y*, G*.
    y_tab, g_tab = species_pair_table(params)
    y_star, g_star = y_tab[pl.species_i, pl.species_j], g_tab[pl.species_i, pl.species_j]
    theta = params.soft_theta
    contact = hertz_mindlin_contact(
        n=nrm,
        delta=jnp.where(valid, delta, -1.0),
        v_rel=p.v[i] - p.v[j],
        omega_i=p.omega[i],
        omega_j=p.omega[j],
        c_i=r_i - 0.5 * delta,
        c_j=r_j - 0.5 * delta,
        r_star=r_star,
        m_star=m_star,
        y_star=y_star,
        g_star=g_star,
        beta=mat.damping_beta(params.restitution),
        mu_s=params.mu_s / theta,
        mu_r=params.mu_r / theta,
        xi=xi,
        roll=roll,
        dt=dt,
        rolling_model=config.rolling_model,
        tangential_cap=config.tangential_cap,
    )
    force_i = contact.force_i
    if config.cohesion:
        vdw = cohesion_magnitude(
            lambda a, s: hamaker_sphere_sphere(a, s, r_i, r_j),
            params.hamaker,
            gap,
            params.s_min,
            config.cohesion_range * r_star,
            theta,
            params.soft_shift,
            params.soft_gap,
        )
        force_i = force_i - vdw[:, None] * nrm
    w = jnp.where(valid, jnp.maximum(p.weight[i], p.weight[j]), 0.0)
    w_roll = w if config.scale_rolling else jnp.where(valid, 1.0, 0.0)
    f = w[:, None] * force_i
    t_i = w[:, None] * contact.torque_i + w_roll[:, None] * contact.rolling_torque_i
    t_j = w[:, None] * contact.torque_j - w_roll[:, None] * contact.rolling_torque_i
    return f, t_i, t_j, contact.xi, contact.roll


def _pair_forces_xla(config: DEMConfig, params: DEMParams, p: Particles, pl: PairList, dt):
    """(force (N,3), torque (N,3), xi (P,3), roll (P,3)) of one PairList, pure JAX."""
    n = p.x.shape[0]
    f, t_i, t_j, xi, roll = _pair_terms(params, config, p, pl, pl.i, pl.j, pl.xi, pl.roll, dt)
    force = _segment_sum(f, pl.i, n, True) - _segment_sum(f, pl.j, n, False)
    torque = _segment_sum(t_i, pl.i, n, True) + _segment_sum(t_j, pl.j, n, False)
    return force, torque, xi, roll


_ROLLING_CODES = {"cdt": 0, "epsd2": 1, "none": 2}
# Slots per chunk when a native kernel shares a list's law evaluations over XLA's CPU
# thread pool (lists of fewer than two chunks stay on one thread: a 131-particle impact
# has ~450 slots, a packed batch of 50 of them ~23 000). Same results for any value.
NATIVE_CHUNK_SLOTS = 2048


def _law_scalars(params, config, dt, restitution, mu_s, mu_r, hamaker) -> tuple:
    """The contact law's constants as the native kernels read them, in order (pairs and
    walls differ only in their restitution, friction and Hamaker constant)."""
    theta = params.soft_theta
    return (
        mat.damping_beta(restitution),
        mu_s / theta,
        mu_r / theta,
        hamaker,
        params.s_min,
        config.cohesion_range,
        theta,
        params.soft_shift,
        params.soft_gap,
        dt,
        SQRT_FIVE_SIXTHS,
    )


def _f64_vector(*values):
    """The kernels' scalar constants as one (k,) float64 array (in the kernel's order)."""
    return jnp.stack([jnp.asarray(v, jnp.float64) for v in values])


def _native_call(target, config: DEMConfig, cohesion: bool, n: int, before, xi, roll, after):
    """Call a native contact kernel on its inputs ``(*before, xi, roll, *after)``: outputs
    force, torque (N,3) and the new xi, roll (P,3); attributes are the law's options and
    the threading chunk.

    The new histories are written over the old ones (aliased buffers), so a compiled step
    loop carries them without copying them every step (a packed batch's step loop held six
    such copies, one per history of each list)."""
    f64 = jnp.float64
    vec_n, vec_p = jax.ShapeDtypeStruct((n, 3), f64), jax.ShapeDtypeStruct(xi.shape, f64)
    xi_at = len(before)
    call = jax.ffi.ffi_call(
        target,
        (vec_n, vec_n, vec_p, vec_p),
        vmap_method="sequential",
        input_output_aliases={xi_at: 2, xi_at + 1: 3},
    )
    args = (*before, xi, roll, *after)
    return call(
        *args,
        rolling_model=np.int64(_ROLLING_CODES[config.rolling_model]),
        tangential_cap=np.int64(_CAP_CODES[config.tangential_cap]),
        cohesion=np.int64(cohesion),
        scale_rolling=np.int64(bool(config.scale_rolling)),
        chunk_slots=np.int64(NATIVE_CHUNK_SLOTS),
    )


_CAP_CODES = {"liggghts": 0, "total": 1}


@partial(jax.custom_jvp, nondiff_argnums=(0,))
def _pair_forces_native(config: DEMConfig, params: DEMParams, p: Particles, pl: PairList, dt):
    """What :func:`_pair_forces_xla` returns, from the fused C++ kernel (CPU).

    Same law, operation by operation (``jaxdpi/native/pair_kernel.cc``). Derivatives are
    those of the JAX law (the custom JVP below), so ``grad`` and ``jvp`` see no change.
    """
    from jaxdpi.native import PAIR_TARGET, ensure_registered

    ensure_registered()
    n = p.x.shape[0]
    y_tab, g_tab = species_pair_table(params)
    scalars = _f64_vector(
        y_tab[pl.species_i, pl.species_j],
        g_tab[pl.species_i, pl.species_j],
        *_law_scalars(params, config, dt, params.restitution, params.mu_s, params.mu_r,
                      params.hamaker),
    )  # fmt: skip
    return _native_call(
        PAIR_TARGET, config, bool(config.cohesion), n,
        (p.x, p.v, p.omega, p.radius, p.mass, p.weight,
         pl.i.astype(jnp.int32), pl.j.astype(jnp.int32)),
        pl.xi, pl.roll, (scalars,),
    )  # fmt: skip


@_pair_forces_native.defjvp
def _pair_forces_native_jvp(config, primals, tangents):
    # Tangents from the JAX law; its primal output is not used (the native one is).
    _, tangent_out = jax.jvp(partial(_pair_forces_xla, config), primals, tangents)
    return _pair_forces_native(config, *primals), tangent_out


def _use_native(config: DEMConfig) -> bool:
    kernel = config.pair_kernel
    if kernel == "auto":  # $JAXDPI_PAIR_KERNEL (xla/native) decides for every 'auto' config
        kernel = os.environ.get("JAXDPI_PAIR_KERNEL", "auto") or "auto"
        if kernel not in PAIR_KERNELS:
            raise ValueError(
                f"$JAXDPI_PAIR_KERNEL must be one of {', '.join(PAIR_KERNELS)}, got {kernel!r}"
            )
    if kernel == "xla":
        return False
    if kernel == "auto":
        from jaxdpi.native import available

        return jax.default_backend() == "cpu" and available()
    if jax.default_backend() != "cpu":
        raise ValueError(
            f"pair_kernel='native' runs on the CPU only; the default backend is "
            f"{jax.default_backend()!r} (use 'auto' or 'xla')"
        )
    return True


def resolved_pair_kernel(config: DEMConfig) -> str:
    """'native' or 'xla': the pair kernel ``config.pair_kernel`` selects on this machine."""
    return "native" if _use_native(config) else "xla"


def pair_forces(params: DEMParams, config: DEMConfig, p: Particles, pl: PairList, dt):
    """Forces (N,3), torques (N,3) and the updated list for one PairList.

    ``config.pair_kernel`` picks the JAX law or the fused native kernel (same results to
    round-off, ``tests/test_native_pair_kernel.py``).
    """
    kernel = _pair_forces_native if _use_native(config) else _pair_forces_xla
    force, torque, xi, roll = kernel(config, params, p, pl, dt)
    return force, torque, eqx.tree_at(lambda q: (q.xi, q.roll), pl, (xi, roll))


def wall_forces(params: DEMParams, config: DEMConfig, p: Particles, geometry, wall_lists, dt):
    """Force (N,3), torque (N,3) and updated lists from all walls at once.

    Each wall only supplies distances and normals for its own listed particles; the
    contact law then runs once over the concatenation of all wall lists (one kernel
    instead of one per wall: per-kernel overhead dominates small lists on CPU), as the
    JAX law or the fused native kernel (``config.pair_kernel`` decides for pairs and
    walls alike; same results to round-off, ``tests/test_native_pair_kernel.py``).
    """
    idx = jnp.concatenate([wl.idx for wl in wall_lists])
    d_parts, n_parts, coh_parts = [], [], []
    for wall, wl in zip(geometry, wall_lists):
        d_w, n_w = wall.distance(p.x[wl.idx])
        d_parts.append(d_w)
        n_parts.append(n_w)
        coh_parts.append(jnp.full(wl.capacity, bool(wall.cohesive)))
    d, nrm, cohesive = (
        jnp.concatenate(d_parts),
        jnp.concatenate(n_parts),
        jnp.concatenate(coh_parts),
    )
    xi_in = jnp.concatenate([wl.xi for wl in wall_lists])
    roll_in = jnp.concatenate([wl.roll for wl in wall_lists])
    law = _wall_law_native if _use_native(config) else _wall_law_xla
    any_cohesive = any(w.cohesive for w in geometry)
    force, torque, xi, roll = law(
        config, any_cohesive, params, p, idx, d, nrm, cohesive, xi_in, roll_in, dt
    )
    new_lists, start = [], 0
    for wl in wall_lists:
        stop = start + wl.capacity
        new_lists.append(
            eqx.tree_at(lambda q: (q.xi, q.roll), wl, (xi[start:stop], roll[start:stop]))
        )
        start = stop
    return force, torque, tuple(new_lists)


def _wall_star(params: DEMParams):
    """(S,) Y* and G* of each species against the wall (Pa)."""
    y, nu = params.young, params.poisson
    y_star = mat.effective_young(y, nu, params.young_wall, params.poisson_wall)
    g_star = mat.effective_shear(y, nu, params.young_wall, params.poisson_wall)
    return y_star, g_star


def _wall_law_xla(config, any_cohesive, params, p: Particles, idx, d, nrm, cohesive, xi, roll, dt):
    """The wall contact law over the concatenated wall slots, pure JAX.

    Args: idx (P,) particle of each slot (N: empty); d (P,) centre-to-wall distance (m)
    and nrm (P,3) the wall's unit normal towards the particle, from the walls' geometry;
    cohesive (P,) bool, the slot's wall attracts; xi, roll (P,3) histories.
    Returns (force (N,3), torque (N,3), xi (P,3), roll (P,3)).
    """
    n = p.x.shape[0]
    reachable = (idx < n) & jnp.isfinite(d)
    d = jnp.where(reachable, d, 1.0)  # finite stand-in; masked below
    r = p.radius[idx]
    gap = d - r
    delta = jnp.where(reachable, -gap, -1.0)
    y_tab, g_tab = _wall_star(params)
    species = p.species[idx]
    y_star, g_star = y_tab[species], g_tab[species]
    theta = params.soft_theta
    omega = p.omega[idx]
    contact = hertz_mindlin_contact(
        n=nrm,
        delta=delta,
        v_rel=p.v[idx],
        omega_i=omega,
        omega_j=jnp.zeros_like(omega),
        c_i=jnp.maximum(d, 0.0),  # the contact point lies on the wall
        c_j=jnp.zeros_like(d),
        r_star=r,
        m_star=p.mass[idx],
        y_star=y_star,
        g_star=g_star,
        beta=mat.damping_beta(params.restitution_wall),
        mu_s=params.mu_s_wall / theta,
        mu_r=params.mu_r_wall / theta,
        xi=xi,
        roll=roll,
        dt=dt,
        rolling_model=config.rolling_model,
        tangential_cap=config.tangential_cap,
    )
    force_i = contact.force_i
    if any_cohesive:
        vdw = cohesion_magnitude(
            lambda a, s: hamaker_sphere_wall(a, s, r),
            params.hamaker_wall,
            gap,
            params.s_min,
            config.cohesion_range * r,
            theta,
            params.soft_shift,
            params.soft_gap,
        )
        force_i = force_i - jnp.where(reachable & cohesive, vdw, 0.0)[:, None] * nrm
    w = jnp.where(reachable, p.weight[idx], 0.0)
    w_roll = w if config.scale_rolling else jnp.where(reachable, 1.0, 0.0)
    f = w[:, None] * force_i
    t = w[:, None] * contact.torque_i + w_roll[:, None] * contact.rolling_torque_i
    force = _segment_sum(f, idx, n, False)
    torque = _segment_sum(t, idx, n, False)
    return force, torque, contact.xi, contact.roll


@partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def _wall_law_native(
    config, any_cohesive, params, p: Particles, idx, d, nrm, cohesive, xi, roll, dt
):
    """What :func:`_wall_law_xla` returns, from the fused C++ kernel (CPU); derivatives
    are those of the JAX law (the custom JVP below)."""
    from jaxdpi.native import WALL_TARGET, ensure_registered

    ensure_registered()
    n = p.x.shape[0]
    y_tab, g_tab = _wall_star(params)
    scalars = _f64_vector(
        *_law_scalars(params, config, dt, params.restitution_wall, params.mu_s_wall,
                      params.mu_r_wall, params.hamaker_wall),
    )  # fmt: skip
    star = jnp.concatenate([jnp.asarray(y_tab, jnp.float64), jnp.asarray(g_tab, jnp.float64)])
    i32 = jnp.int32
    return _native_call(
        WALL_TARGET, config, bool(any_cohesive), n,
        (p.v, p.omega, p.radius, p.mass, p.weight, p.species.astype(i32),
         idx.astype(i32), d, nrm, cohesive.astype(i32)),
        xi, roll, (star, scalars),
    )  # fmt: skip


@_wall_law_native.defjvp
def _wall_law_native_jvp(config, any_cohesive, primals, tangents):
    _, tangent_out = jax.jvp(partial(_wall_law_xla, config, any_cohesive), primals, tangents)
    return _wall_law_native(config, any_cohesive, *primals), tangent_out


def total_forces(params, config, geometry, p: Particles, pair_lists, wall_lists, dt):
    """All forces and torques on all particles, plus updated contact histories.

    Args:
        params: DEMParams. config: DEMConfig (static). geometry: tuple of walls.
        p: particles at the current positions/velocities.
        pair_lists: tuple of PairList; wall_lists: tuple of WallList (one per wall).
        dt: time step (s).

    Returns:
        ForceResult.
    """
    force = p.total_mass[:, None] * params.gravity
    torque = jnp.zeros_like(p.x)
    new_pairs, new_walls = [], ()
    for pl in pair_lists:
        f, t, pl = pair_forces(params, config, p, pl, dt)
        force, torque = force + f, torque + t
        new_pairs.append(pl)
    if geometry:
        f, t, new_walls = wall_forces(params, config, p, geometry, wall_lists, dt)
        force, torque = force + f, torque + t
    active = p.active[:, None]
    return ForceResult(
        jnp.where(active, force, 0.0),
        jnp.where(active, torque, 0.0),
        tuple(new_pairs),
        tuple(new_walls),
    )
