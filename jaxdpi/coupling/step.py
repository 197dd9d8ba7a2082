"""The two-way coupled CFD–DEM step: ``coupled_step(setup, state) -> state``.

One coupling step advances the gas by one Δt_CFD and the particles by K DEM steps of
Δt_DEM = Δt_CFD / K (authors: Δt_CFD = 1e-5 s, K = 1000). The order, per step n → n+1:

1. **DEM block.** K velocity-Verlet steps with the neighbour lists rebuilt inside the
   compiled loop. The gas fields are frozen. The fluid force on each particle is either
   *held* at the value computed at the end of the previous step (CFDEMcoupling's way),
   or the drag is *re-evaluated every DEM step* (``drag_mode="substep"``) against the
   frozen gas velocity and ε, at the particle's current position and velocity; the
   pressure-gradient force is held in both modes.
2. **Mapping.** ε^{n+1} from the particles' new positions by the 29-point ``divided``
   scheme (:mod:`jaxdpi.coupling.mapping`), and each particle's drag coefficient β_p
   (primary drag law × primaries, :mod:`jaxdpi.coupling.drag`) from ε^{n+1} and the slip
   against u^n, both interpolated trilinearly at the particle centre.
3. **Gas step** with the drag treated implicitly: the gas feels Σ_p W_pf β_p (v_p − u_f)
   with u at t^{n+1}, solved together with the pressure (:class:`jaxdpi.cfd.GasForcing`);
   W_pf are the trilinear weights of the interpolation, so the gas source is the exact
   transpose of what the particles see. In ``substep`` mode the gas also receives, as an
   explicit source, the difference between the drag the particles actually received in
   the block and what the previous gas step booked.
4. **Particle forces for the next block**: drag β_p (u^{n+1}@p − v_p) and the
   pressure-gradient force −V_p ∇p^{n+1} on the 29 points. The gas has already booked
   exactly the opposite impulse, so the mixture momentum
   ``M_gas + M_particles + Δt_CFD Σ_p booked_p`` (``booked`` = the impulse in flight,
   :func:`total_momentum`) is conserved to round-off in a periodic box (tested).

The gas velocity at a particle is interpolated trilinearly (default) or taken from the
cell holding it (``interpolation="cell"``); the transpose of the same map deposits the reaction. The ε in the
drag law is the mean ε of the cells holding the particle's 29
mapping points.

Particles get gas forces only inside the gas box and in fluid cells (cell-centred solid
indicator < ½); elsewhere (the DEM-only region, inside a wall) they get none and deposit
no volume.

Representative particles: every gas quantity is per primary particle times the number
of primaries ``primaries`` (N for a representative API, N for a DPM parcel, 1 for a
carrier), evaluated at the *primary* diameter 2 r (w / primaries)^(1/3); the volume a
particle stands for is w × 4/3 π r³ (its own volume for a parcel). So N primaries at
one position and one representative of weight N give the same force, gas source and ε
(tested).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from jaxdpi import cfd
from jaxdpi.cfd import _staggered as st
from jaxdpi.coupling import drag as drag_laws
from jaxdpi.coupling import interpolate as ip
from jaxdpi.coupling import mapping
from jaxdpi.dem.integrate import (
    DEMState,
    rebuild_if_needed,
    refresh_forces,
    verlet_step_forced,
)
from jaxdpi.dem.params import DEMConfig, DEMParams

DRAG_MODES = ("substep", "held")


@dataclasses.dataclass(frozen=True)
class CouplingConfig:
    """Static coupling choices (changing them recompiles).

    Attributes:
      substeps: K, DEM steps per gas step (Δt_DEM = Δt_CFD / K); authors: 1000.
      drag_law: a key of :data:`jaxdpi.coupling.drag.DRAG_LAWS` (paper: ``"wen_yu"``).
      drag: apply the drag force (and its reaction).
      pressure_force: apply −V_p ∇p (and its reaction through ε ∇p in the gas).
      drag_mode: ``"held"`` (default: drag held over the block, as CFDEMcoupling does;
        unstable once Δt_CFD exceeds about twice a particle's drag relaxation time) or
        ``"substep"`` (drag re-evaluated every DEM step against the frozen gas fields;
        stable for particles that relax faster than Δt_CFD, such as free 2 µm API with
        τ ≈ 2e-5 s, at the price of an interpolation per DEM step: measured 1.6-3× the
        DEM step cost of a 28-particle pile).
      interpolation: gas velocity at a particle interpolated ``"trilinear"`` (default:
        continuous in the position) or taken from the cell holding it (``"cell"``,
        CFDEMcoupling without ``interpolation``); the reaction is deposited with the
        transpose of the same map. On the Ergun fixed bed the two give the same pressure
        drop to 1e-4 (experiments/COUPLING_NOTES.md).
      two_way: give the gas the reaction of the drag (``False``: one-way coupling, the
        gas only sees ε; for validation against single-particle analytic solutions).
      buoyancy: add the Archimedes force −ρ_f V g (V the volume the particle stands for,
        g the DEM gravity) to every particle in the gas, held over the block like the
        pressure-gradient force. The gas has no gravity, so its pressure has no
        hydrostatic part and −V ∇p carries no buoyancy; the gas gets no reaction (the
        hydrostatic pressure this stands for is borne by the walls), as CFDEMcoupling's
        ``Archimedes`` model. Off by default: the size is ρ_f/ρ_p of the weight, 8e-4
        for lactose in air.
    """

    substeps: int = 1000
    drag_law: str = "wen_yu"
    drag: bool = True
    pressure_force: bool = True
    drag_mode: str = "held"
    two_way: bool = True
    interpolation: str = "trilinear"
    buoyancy: bool = False

    def __post_init__(self):
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ValueError(
                f"substeps (DEM steps per gas step) must be an integer >= 1, got {self.substeps}"
            )
        drag_laws.check_drag_law(self.drag_law)
        if self.interpolation not in ip.INTERPOLATIONS:
            raise ValueError(
                f"interpolation must be one of {ip.INTERPOLATIONS}, got {self.interpolation!r}"
            )
        if self.drag_mode not in DRAG_MODES:
            raise ValueError(f"drag_mode must be one of {DRAG_MODES}, got {self.drag_mode!r}")


class CouplingParams(eqx.Module):
    """Traced coupling parameters. eps_min: lower clip of ε (authors: 0.3)."""

    eps_min: jax.Array

    @staticmethod
    def create(eps_min=0.3):
        if not 0.0 < float(eps_min) < 1.0:
            raise ValueError(
                f"eps_min (lower clip of the gas volume fraction) must be in (0, 1), got {eps_min}"
            )
        return CouplingParams(eps_min=jnp.asarray(float(eps_min)))


class CoupledSetup(eqx.Module):
    """Everything a coupled step needs besides the state (params traced, config static).

    ``vmap`` over a batch of setups (e.g. ``dem.hamaker`` or ``gas.inlet_rate``) with
    :func:`eqx.filter_vmap` sweeps parameters in one compiled call.
    """

    dem: DEMParams
    gas: cfd.GasParams
    coupling: CouplingParams
    walls: tuple
    dem_config: DEMConfig = eqx.field(static=True)
    config: CouplingConfig = eqx.field(static=True)

    @property
    def dt_dem(self):
        return self.gas.dt / self.config.substeps


class CoupledState(eqx.Module):
    """Evolving coupled state.

    Attributes:
      dem: DEMState; its ``external_force`` is the held fluid force (N) of this block.
      gas: GasState.
      primaries: (N,) primary particles each particle stands for (constant).
      fluid_force: (N, 3) fluid part of ``dem.force`` (the force at the last DEM step).
      booked: (N, 3) fluid force [N] the gas has booked the reaction of for the coming
        block (its impulse Δt_CFD × booked is in flight between gas and particles).
      n: () int coupling steps taken.
    """

    dem: DEMState
    gas: cfd.GasState
    primaries: jax.Array
    fluid_force: jax.Array
    booked: jax.Array
    n: jax.Array


# --- per-particle gas quantities ------------------------------------------


def primary_diameter(particles, primaries):
    """(N,) diameter [m] of one primary: 2 r (w / primaries)^(1/3)."""
    return 2.0 * particles.radius * (particles.weight / primaries) ** (1.0 / 3.0)


def represented_volume(particles):
    """(N,) solid volume [m³] a particle stands for: w × 4/3 π r³."""
    return particles.weight * (4.0 / 3.0) * jnp.pi * particles.radius**3


def in_gas(gas_params: cfd.GasParams, x, active):
    """(N,) True where a particle gets gas forces: active, in the gas box, in a fluid cell."""
    cfg = gas_params.config
    ok = active
    for a in range(3):
        if not cfg.periodic(a):
            lo = cfg.origin[a]
            ok = ok & (x[:, a] >= lo) & (x[:, a] <= lo + cfg.shape[a] * cfg.spacing)
    chi = ip.sample(ip.stencil(cfg, ip.CENTRES, x), gas_params.chi_c)
    return ok & (chi < 0.5)


def drag_beta(setup: CoupledSetup, eps_field, u_faces, particles, primaries, mask):
    """Drag coefficients and what they were built from.

    Returns:
      ``(beta, u_at, stencils)``: (N,) β [kg/s] (primary β × primaries, zero where
      ``mask`` is False), (N, 3) gas velocity at the particles [m/s], the three velocity
      stencils (for the transpose deposit).
    """
    cfg = setup.gas.config
    x = particles.x
    stencils = ip.velocity_stencils(cfg, x, setup.config.interpolation)
    u_at = ip.gas_velocity(stencils, u_faces)
    # ε seen by the drag: the mean over the cells that the particle's own 29 mapping
    # points fall in, i.e. the cells its volume went into. Interpolating ε trilinearly
    # instead mixed a bed's surface layer with the empty cells beyond it (measured on the
    # Ergun bed: the fixed-bed pressure drop came out 0.80 of the drag law's value).
    cells = mapping.point_cells(cfg, x, particles.radius)
    eps_at = jnp.mean(eps_field.reshape(-1)[cells], axis=-1)
    beta = primaries * drag_laws.drag_coefficient(
        setup.config.drag_law,
        primary_diameter(particles, primaries),
        eps_at,
        u_at - particles.v,
        setup.gas.rho,
        setup.gas.nu,
    )
    beta = jnp.where(mask & setup.config.drag, beta, 0.0)
    return beta, u_at, stencils


def _substep_drag(setup: CoupledSetup, gas_state, primaries):
    """``particles -> (N,3)`` drag against the frozen gas fields (``substep`` mode)."""

    def f(particles):
        mask = in_gas(setup.gas, particles.x, particles.active)
        beta, u_at, _ = drag_beta(setup, gas_state.eps, gas_state.u, particles, primaries, mask)
        return beta[:, None] * (u_at - particles.v)

    return f


# --- the step ---------------------------------------------------------------


def _dem_block(setup: CoupledSetup, state: CoupledState):
    """K DEM steps. Returns (dem state, fluid force at the last step, mean fluid force
    delivered over the block (N,3): the trapezoid average velocity Verlet applies)."""
    k = setup.config.substeps
    dt = setup.dt_dem
    substep = setup.config.drag_mode == "substep" and setup.config.drag
    extra = _substep_drag(setup, state.gas, state.primaries) if substep else None

    def one(carry, _):
        dem, last, acc = carry
        dem = rebuild_if_needed(setup.dem_config, setup.walls, dem, dt)
        dem, f_extra = verlet_step_forced(setup.dem, setup.dem_config, setup.walls, dem, dt, extra)
        f_fluid = dem.external_force + f_extra
        return (dem, f_fluid, acc + 0.5 * (last + f_fluid)), None

    init = (state.dem, state.fluid_force, jnp.zeros_like(state.fluid_force))
    (dem, last, acc), _ = jax.lax.scan(one, init, None, length=k)
    return dem, last, acc / k


class Exchange(NamedTuple):
    """What the mapping hands the gas step, and what it was built from."""

    forcing: cfd.GasForcing
    beta: jax.Array  # (N,) drag coefficient [kg/s]
    stencils: tuple  # velocity stencils at the particles
    cells: jax.Array  # (N, 29) cells of the 29 points
    volume: jax.Array  # (N,) mapped solid volume [m³] (zero without gas force)
    mask: jax.Array  # (N,) particles that get gas forces


def gas_exchange(setup: CoupledSetup, gas: cfd.GasState, particles, primaries, correction=None):
    """Map particles onto the grid: ε^{n+1}, the implicit drag fields and the forcing.

    Args:
      gas: gas state at t^n (its u gives the slip for β). particles: at t^{n+1}.
      correction: (N, 3) explicit extra reaction (particle force) to deposit, or None.
    """
    gp, cfg = setup.gas, setup.gas.config
    mask = in_gas(gp, particles.x, particles.active)
    volume = jnp.where(mask, represented_volume(particles), 0.0)
    cells = mapping.point_cells(cfg, particles.x, particles.radius)
    eps_new = mapping.void_fraction(cfg, cells, volume, setup.coupling.eps_min)
    beta, _, stencils = drag_beta(setup, eps_new, gas.u, particles, primaries, mask)
    zeros = tuple(jnp.zeros(cfg.face_shape(d)) for d in range(3))
    cell_volume = cfg.spacing**3
    if setup.config.two_way and setup.config.drag:
        eps_faces = st.faces_of_scalar(cfg, eps_new)
        scale = tuple(1.0 / (gp.rho * e * cell_volume) for e in eps_faces)
        drag_rate = tuple(s * ip.deposit(sc, beta) for s, sc in zip(scale, stencils, strict=True))
        drag_accel = tuple(
            s * ip.deposit(sc, beta * particles.v[:, d])
            for d, (s, sc) in enumerate(zip(scale, stencils, strict=True))
        )
    else:
        drag_rate = drag_accel = None
    if setup.config.two_way and correction is not None:
        force = tuple(-f / cell_volume for f in ip.deposit_vector(stencils, correction))
    else:
        force = zeros
    forcing = cfd.GasForcing(eps=eps_new, force=force, drag_rate=drag_rate, drag_accel=drag_accel)
    return Exchange(forcing, beta, stencils, cells, volume, mask)


def particle_fluid_force(setup: CoupledSetup, gas: cfd.GasState, particles, ex: Exchange):
    """(N, 3) drag β (u@p − v) and (N, 3) pressure-gradient force −V ∇p [N] from ``gas``."""
    u_at = ip.gas_velocity(ex.stencils, gas.u)
    drag_force = ex.beta[:, None] * (u_at - particles.v)
    if setup.config.pressure_force:
        cfg = setup.gas.config
        press = mapping.pressure_force(cfg, gas.p, ex.cells, ex.volume)
        press = jnp.where(ex.mask[:, None], press, 0.0)
    else:
        press = jnp.zeros_like(drag_force)
    return drag_force, press


def buoyancy_force(setup: CoupledSetup, particles):
    """(N, 3) Archimedes force −ρ_f V g [N] on particles in the gas (zero when
    ``config.buoyancy`` is off); V = w × 4/3 π r³, the volume a particle stands for."""
    if not setup.config.buoyancy:
        return jnp.zeros_like(particles.x)
    mask = in_gas(setup.gas, particles.x, particles.active)
    f = -setup.gas.rho * represented_volume(particles)[:, None] * setup.dem.gravity[None, :]
    return jnp.where(mask[:, None], f, 0.0)


def _next_block(setup: CoupledSetup, dem, gas, primaries, last_fluid, drag_force, press, n):
    """State for the next block: held force, stored force switched to the new fluid force."""
    booked = drag_force + press  # what the gas takes the reaction of (not the buoyancy)
    buoyancy = buoyancy_force(setup, dem.particles)
    if setup.config.drag_mode == "substep" and setup.config.drag:
        held = press + buoyancy
        start = held + _substep_drag(setup, gas, primaries)(dem.particles)
    else:
        held = start = booked + buoyancy
    # The force stored for the next first half kick switches to the new fluid force.
    dem = eqx.tree_at(
        lambda s: (s.force, s.external_force), dem, (dem.force - last_fluid + start, held)
    )
    return CoupledState(
        dem=dem, gas=gas, primaries=primaries, fluid_force=start, booked=booked, n=n
    )


def coupled_step(setup: CoupledSetup, state: CoupledState) -> CoupledState:
    """Advance gas and particles by one Δt_CFD (pure; ``jit``, ``vmap``, ``grad`` apply)."""
    dem, last_fluid, delivered = _dem_block(setup, state)
    substep = setup.config.drag_mode == "substep" and setup.config.drag
    # What the particles received beyond what the gas booked last step (substep mode).
    # The held buoyancy (a function of the block's start state) has no gas reaction.
    correction = (
        delivered - state.booked - buoyancy_force(setup, state.dem.particles) if substep else None
    )
    ex = gas_exchange(setup, state.gas, dem.particles, state.primaries, correction)
    gas = cfd.step(setup.gas, state.gas, ex.forcing)
    drag_force, press = particle_fluid_force(setup, gas, dem.particles, ex)
    return _next_block(setup, dem, gas, state.primaries, last_fluid, drag_force, press, state.n + 1)


def init_state(setup: CoupledSetup, dem: DEMState, gas: cfd.GasState | None = None, primaries=None):
    """Coupled state from a DEM state (with built lists) and a gas state (default: at rest).

    The DEM forces are recomputed for ``setup.dem``; ε of the gas state is set from the
    particles (so the first gas step sees no spurious ∂ε/∂t) and the first block's fluid
    force is computed from the initial fields.
    """
    # Forces for these parameters (the DEM state may come from other ones, e.g. in a sweep).
    dem = refresh_forces(setup.dem, setup.dem_config, setup.walls, dem, setup.dt_dem)
    p = dem.particles
    primaries = p.weight if primaries is None else jnp.asarray(primaries, dtype=p.x.dtype)
    gas = cfd.init_state(setup.gas) if gas is None else gas
    ex = gas_exchange(setup, gas, p, primaries)
    gas = eqx.tree_at(lambda g: g.eps, gas, ex.forcing.eps)
    drag_force, press = particle_fluid_force(setup, gas, p, ex)
    return _next_block(
        setup, dem, gas, primaries, dem.external_force, drag_force, press, jnp.asarray(0, jnp.int32)
    )


def advance(setup: CoupledSetup, state: CoupledState, n_steps: int) -> CoupledState:
    """``n_steps`` coupled steps in one ``lax.scan`` (checkpointed per step for ``grad``)."""

    @jax.checkpoint
    def one(s, _):
        return coupled_step(setup, s), None

    return jax.lax.scan(one, state, None, length=int(n_steps))[0]


# --- diagnostics ------------------------------------------------------------


def gas_momentum(gas_params: cfd.GasParams, gas: cfd.GasState):
    """(3,) gas momentum ρ h³ Σ_faces ε_f u_f [kg m/s] (interior faces of periodic axes)."""
    cfg = gas_params.config
    eps_faces = st.faces_of_scalar(cfg, gas.eps)
    return jnp.stack(
        [
            gas_params.rho * cfg.spacing**3 * jnp.sum(e * u)
            for e, u in zip(eps_faces, gas.u, strict=True)
        ]
    )


def total_momentum(setup: CoupledSetup, state: CoupledState):
    """(3,) M_gas + M_particles + Δt_CFD Σ booked: conserved by :func:`coupled_step`."""
    return (
        gas_momentum(setup.gas, state.gas)
        + state.dem.particles.momentum()
        + setup.gas.dt * jnp.sum(state.booked, axis=0)
    )
