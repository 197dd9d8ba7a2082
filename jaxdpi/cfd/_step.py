"""The gas step: ``step(params, state, forcing) -> state``.

One forward-Euler step of the volume-fraction momentum equation with
sub-grid viscosity, implicit Brinkman penalisation of the solid and an
ε-weighted projection (docs/physics.md §5):

1. ν_t from the configured model at t^n;
2. (ε u)* = ε^n u^n + Δt [−∇·(ε u u) + ∇·(ε ν_eff (∇u + ∇uᵀ)) + f/ρ],
   u* = (ε u)* / ε^{n+1};
3. implicit Brinkman penalisation u** = u* / (1 + Δt K), K = χ / (η + τ_w (1 − χ)),
   :func:`penalise` — unconditionally stable, so cells that are almost solid
   do not limit Δt (Angot, Bruneau & Fabrie, Numer. Math. 81 (1999) 497);
   τ_w is a fixed time (:func:`jaxdpi.cfd._setup.wall_time`), so the steady
   state, and with it the effective wall, does not depend on Δt;
4. wall, inlet and outlet values on the box faces at t^{n+1};
5. projection onto ∂ε/∂t + ∇·(ε u) = 0 (:mod:`._pressure`).

Everything physical is a traced leaf of :class:`GasParams` (so ``vmap`` and
``grad`` reach it); only the discretisation (:class:`GasConfig`) is static.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from jaxdpi.cfd import _les, _pressure
from jaxdpi.cfd import _momentum as mom
from jaxdpi.cfd import _staggered as st
from jaxdpi.cfd._config import GasConfig


class GasParams(eqx.Module):
    """Physical parameters and geometry (all arrays are traced).

    Attributes:
      config: static discretisation.
      rho: gas density [kg/m³]; nu: kinematic viscosity [m²/s]; dt: step [s].
      eta: penalisation time [s] of fully solid faces (permeability / ν);
        small → impermeable.
      wall_time: penalisation time τ_w [s] of partly solid faces (see
        :func:`penalise`); set by the constructors from the grid's viscous and
        advective time scales (:func:`jaxdpi.cfd._setup.wall_time`).
      inlet_rate: inlet ramp rate [m/s²]; inlet_peak: plateau speed [m/s].
        The inlet speed is ``min(inlet_rate · t, inlet_peak)``.
      cs: Smagorinsky constant (model ``"smagorinsky"``).
      chi: solid indicator on the faces of each component, 3 arrays of
        ``config.face_shape(d)``, values in [0, 1].
      chi_c: solid indicator at cell centres, ``config.shape``.
      inlet_profile: fraction of each inlet-face cell that is open, shape of
        the inlet box face with a singleton on the inlet axis; zeros if none.
    """

    config: GasConfig = eqx.field(static=True)
    rho: jax.Array
    nu: jax.Array
    dt: jax.Array
    eta: jax.Array
    wall_time: jax.Array
    inlet_rate: jax.Array
    inlet_peak: jax.Array
    cs: jax.Array
    chi: tuple
    chi_c: jax.Array
    inlet_profile: jax.Array


class GasState(eqx.Module):
    """Evolving gas fields.

    Attributes:
      t: time [s]; u: face velocities, 3 arrays [m/s]; p: pressure at cell
      centres [Pa] (gauge, outlet = 0); eps: gas volume fraction at cell
      centres; nu_t: eddy viscosity used in the last step [m²/s]; c2: the
      dynamic coefficient C² in use (cell centres); n: steps taken;
      rhs: explicit momentum tendency of the last step (3 face arrays,
      [m/s²], ε-weighted), used by the Adams–Bashforth scheme.
    """

    t: jax.Array
    u: tuple
    p: jax.Array
    eps: jax.Array
    nu_t: jax.Array
    c2: jax.Array
    n: jax.Array
    rhs: tuple


class GasForcing(eqx.Module):
    """What the particles impose on the gas over one step.

    Attributes:
      eps: gas volume fraction at t^{n+1}, cell centres.
      force: explicit momentum source per unit mixture volume on the faces of
        each component [N/m³].
      drag_rate, drag_accel: implicit interphase drag (``None``: none). On each
        face the gas feels ``ε ρ K (v̄ − u^{n+1})`` per unit volume, with
        ``drag_rate`` = K [1/s] and ``drag_accel`` = K v̄ [m/s²] (3 face arrays
        each), K = Σ_p W_pf β_p / (ρ ε_f V_cell). It is solved together with the
        pressure (``u^{n+1} = (û − ∇φ)/(1 + Δt K)``), as CFDEMcoupling's
        implicit ``Ksl`` term: an explicit drag is unstable once
        Δt β/(ρ ε V) > 2, which a packed powder pile exceeds several times.
    """

    eps: jax.Array
    force: tuple
    drag_rate: tuple | None = None
    drag_accel: tuple | None = None


def inlet_speed(params: GasParams, t):
    """Inlet speed [m/s] at time t [s]: linear ramp, then plateau."""
    return jnp.minimum(params.inlet_rate * t, params.inlet_peak)


def init_state(params: GasParams, u=None) -> GasState:
    """Gas at rest (or with face velocities ``u``), ε ≡ 1, at t = 0."""
    cfg = params.config
    if u is None:
        u = tuple(jnp.zeros(cfg.face_shape(d)) for d in range(3))
    zeros = jnp.zeros(cfg.shape)
    return GasState(
        t=jnp.asarray(0.0, dtype=jnp.float64),  # strong type: no second compile
        u=tuple(jnp.asarray(c) for c in u),
        p=zeros,
        eps=jnp.ones(cfg.shape),
        nu_t=zeros,
        c2=zeros,
        n=jnp.asarray(0, dtype=jnp.int32),
        rhs=tuple(jnp.zeros(cfg.face_shape(d)) for d in range(3)),
    )


def no_forcing(params: GasParams, state: GasState) -> GasForcing:
    """Forcing for a gas without particles: ε unchanged, no momentum source."""
    cfg = params.config
    force = tuple(jnp.zeros(cfg.face_shape(d)) for d in range(3))
    return GasForcing(eps=state.eps, force=force)


def _set_plane(x, axis, index, value):
    idx = [slice(None)] * x.ndim
    idx[axis] = slice(index, index + 1)
    return x.at[tuple(idx)].set(value)


def apply_box_bc(params: GasParams, u, t):
    """Impose wall/inlet normal velocities and outlet zero gradient on the box faces."""
    cfg = params.config
    u = list(u)
    for d in range(3):
        if cfg.periodic(d):
            continue
        n = u[d].shape[d] - 1
        for side, (b, inner) in enumerate(((0, 1), (n, n - 1))):
            kind = cfg.bc[d][side]
            if kind == "outlet":
                value = st._take(u[d], d, inner, inner + 1)
            elif cfg.inlet == (d, side):
                # Inflow points into the box: +axis on the lower face.
                sign = 1.0 if side == 0 else -1.0
                value = sign * inlet_speed(params, t) * params.inlet_profile
            else:
                value = 0.0
            u[d] = _set_plane(u[d], d, b, value)
    return tuple(u)


def penalise(u, chi, dt, eta, wall_time):
    """Implicit Brinkman penalisation of face velocities ``u`` [m/s].

    Solves ``(u** − u)/Δt = −K u**`` with the permeability-like coefficient
    ``K = χ / (η + τ_w (1 − χ))`` [1/s]. Fully solid faces (χ = 1) keep a
    fraction η/(η + Δt) of their velocity; a partly solid face relaxes at the
    rate χ / ((1 − χ) τ_w), so at Δt = τ_w the step is the volume-weighted
    penalisation ``u** = (1 − χ) u`` of Kajishima et al., JSME Int. J. B 44
    (2001) 526 (see also Breugem, J. Comput. Phys. 231 (2012) 4469). A uniform
    η alone (K = χ/η) would make every partly solid face a wall and shrink the
    pipe by about half a cell (tested: −6 % centreline velocity at 16 cells
    across against −1 % with this form).

    Why τ_w and not Δt: in a steady state K u = (explicit tendency), so with
    τ_w = Δt the effective wall moved with the time step (its offset depended
    on ν Δt/h², and a Courant-limited Δt made the Poiseuille error change sign
    under refinement). With a fixed τ_w the steady state is independent of Δt,
    and with τ_w ∝ h²/ν the wall offset is a fixed fraction of a cell, so the
    error shrinks ∝ h (experiments/gas_penalisation_model.py).

    Args:
      u: face velocities of one component [m/s]; chi: solid fraction on those
      faces, same shape, in [0, 1]; dt: step [s]; eta: fully-solid time [s];
      wall_time: τ_w [s].
    """
    k = chi / (eta + wall_time * (1.0 - chi))
    return u / (1.0 + dt * k)


def step(params: GasParams, state: GasState, forcing: GasForcing) -> GasState:
    """Advance the gas by ``params.dt`` (pure; jit, vmap and grad apply)."""
    cfg = params.config
    dt = params.dt
    nut, c2 = _les.eddy_viscosity(
        cfg, state.u, params.cs, params.nu, 1.0 - params.chi_c, state.c2, state.n
    )
    adv = mom.advection(cfg, state.u, state.eps, dt)
    visc = mom.viscous(cfg, state.u, state.eps, params.nu + nut)
    eps_old = st.faces_of_scalar(cfg, state.eps)
    eps_new = st.faces_of_scalar(cfg, forcing.eps)
    rhs = tuple(a + w + f / params.rho for a, w, f in zip(adv, visc, forcing.force, strict=True))
    if cfg.time_scheme == "ab2":
        first = state.n == 0
        incr = tuple(
            jnp.where(first, r, 1.5 * r - 0.5 * r0) for r, r0 in zip(rhs, state.rhs, strict=True)
        )
    else:
        incr = rhs
    u_star = tuple(
        penalise((e0 * v + dt * r) / e1, chi, dt, params.eta, params.wall_time)
        for e0, e1, v, r, chi in zip(eps_old, eps_new, state.u, incr, params.chi, strict=True)
    )
    if forcing.drag_rate is None:
        weight = None
    else:
        # Implicit drag: u = a (û − ∇φ) with û = u* + Δt K v̄ and a = 1/(1 + Δt K);
        # the projection then solves ∇·(ε a ∇φ) = ∇·(ε a û) + ∂ε/∂t.
        weight = tuple(1.0 / (1.0 + dt * k) for k in forcing.drag_rate)
        u_star = tuple(
            (v + dt * kv) * a for v, kv, a in zip(u_star, forcing.drag_accel, weight, strict=True)
        )
    t_new = state.t + dt
    u_new = apply_box_bc(params, u_star, t_new)
    phi = 0.0
    for k in range(cfg.projections):
        if k > 0:
            # Re-penalise what the projection put into the solid and project
            # again: alternating the two constraints drives the leak through
            # the solid down (the pressure is the sum of the φ's). Only the
            # solid half of the indicator ramp is re-penalised, so faces on
            # the wall contour (χ = ½) keep the single volume weighting.
            u_new = tuple(
                penalise(v, jnp.clip(2 * c - 1, 0.0, 1.0), dt, params.eta, params.wall_time)
                for v, c in zip(u_new, params.chi, strict=True)
            )
            u_new = apply_box_bc(params, u_new, t_new)
        u_new, dphi = _pressure.project(cfg, u_new, state.eps, forcing.eps, dt, weight)
        phi = phi + dphi
    return GasState(
        t=t_new,
        u=u_new,
        p=params.rho * phi / dt,
        eps=forcing.eps,
        nu_t=nut,
        c2=c2,
        n=state.n + 1,
        # Only Adams–Bashforth needs the tendency next step; passing the old
        # (zero) arrays through keeps Euler from materialising it.
        rhs=rhs if cfg.time_scheme == "ab2" else state.rhs,
    )


def advance(params: GasParams, state: GasState, n_steps: int) -> GasState:
    """``n_steps`` particle-free steps in one ``fori_loop`` (jit with n static)."""

    def body(_, s):
        return step(params, s, no_forcing(params, s))

    return jax.lax.fori_loop(0, n_steps, body, state)


advance_jit = eqx.filter_jit(advance)
