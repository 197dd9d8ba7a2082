"""DEM state, the velocity-Verlet step and compiled rollouts.

Two rollouts share one step:

* :func:`advance` -- a ``lax.while_loop`` that stops early when any particle has moved
  more than skin/2 since the last list build (the host then rebuilds and continues).
  Under ``vmap`` members that must stop are frozen while the others go on, so the same
  rebuild rule works batched (``lax.cond`` would run the rebuild every step there).
  Not reverse-differentiable.
* :func:`rollout` -- a ``lax.scan`` (chunked, with ``jax.checkpoint`` per chunk) that
  rebuilds inside the loop with ``lax.cond``; reverse-differentiable, for ``grad``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from jaxdpi.dem.interactions import total_forces
from jaxdpi.dem.neighbors import build, build_wall, overflowed, wall_overflowed
from jaxdpi.dem.params import DEMConfig, DEMParams
from jaxdpi.dem.particles import Particles


class DEMState(eqx.Module):
    """Everything that evolves in a DEM run.

    Attributes:
        particles: Particles at the current step.
        force, torque: (N,3) forces (N) and torques (N m) at the current positions.
        pair_lists: tuple of PairList (with contact histories).
        wall_lists: tuple of WallList, one per wall (with contact histories).
        x_build: (N,3) positions at the last neighbour-list build (m).
        external_force: (N,3) extra force on each particle (N), e.g. gas drag set by the
            coupling or a pull applied by a test; held constant during a rollout.
        step: () int, steps taken. time: () float, simulated time (s).
        overflow: () bool, sticky: a list build inside :func:`rollout` dropped pairs.
    """

    particles: Particles
    force: jnp.ndarray
    torque: jnp.ndarray
    pair_lists: tuple
    wall_lists: tuple
    x_build: jnp.ndarray
    external_force: jnp.ndarray
    step: jnp.ndarray
    time: jnp.ndarray
    overflow: jnp.ndarray


def _keep_peak_need(old, new, fields, over):
    """``new`` with ``fields`` (the counts a build reports) kept at their peak since the
    list first overflowed (``over(old)``: the previous build had overflowed).

    A list that overflowed inside a compiled loop cannot grow there; the loop goes on
    with the sticky ``overflow`` flag and the host redoes the stretch with lists sized
    from what the builds counted (``runner.dem.grown_after_overflow``). A later build
    that happens to fit must not hide the excess, or the host can only guess (it then
    doubles every list, which a dense pile pays for in pair slots for the rest of a run).
    """
    was_over = over(old)
    values = tuple(
        jnp.where(was_over, jnp.maximum(getattr(old, f), getattr(new, f)), getattr(new, f))
        for f in fields
    )
    return eqx.tree_at(lambda q: tuple(getattr(q, f) for f in fields), new, values)


def rebuild_lists(geometry, state: DEMState) -> DEMState:
    """Rebuild every pair and wall list at the current positions (histories carried).

    After an overflow each list reports the largest need seen since (see
    :func:`_keep_peak_need`)."""
    lists = tuple(
        _keep_peak_need(pl, build(pl, state.particles), ("count", "max_occupancy"), overflowed)
        for pl in state.pair_lists
    )
    wall_lists = tuple(
        _keep_peak_need(wl, build_wall(wl, w, state.particles), ("count",), wall_overflowed)
        for w, wl in zip(geometry, state.wall_lists)
    )
    over = state.overflow
    for pl in lists:
        over = over | overflowed(pl)
    for wl in wall_lists:
        over = over | wall_overflowed(wl)
    return eqx.tree_at(
        lambda s: (s.pair_lists, s.wall_lists, s.x_build, s.overflow),
        state,
        (lists, wall_lists, state.particles.x, over),
    )


def refresh_forces(params, config, geometry, state: DEMState, dt) -> DEMState:
    """Recompute forces at the current state without moving (used at initialisation)."""
    res = total_forces(
        params, config, geometry, state.particles, state.pair_lists, state.wall_lists, 0.0 * dt
    )
    force = res.force + jnp.where(state.particles.active[:, None], state.external_force, 0.0)
    return eqx.tree_at(lambda s: (s.force, s.torque), state, (force, res.torque))


def _half_kick_drift(state: DEMState, dt):
    """Velocities after the first half kick and positions after the drift."""
    p = state.particles
    active = p.active[:, None]
    inv_m = jnp.where(active, 1.0 / p.total_mass[:, None], 0.0)
    inv_i = jnp.where(active, 1.0 / (p.inertia * p.weight)[:, None], 0.0)
    v_half = p.v + 0.5 * dt * state.force * inv_m
    w_half = p.omega + 0.5 * dt * state.torque * inv_i
    return v_half, w_half, p.x + dt * v_half, inv_m, inv_i


def needs_rebuild(config: DEMConfig, state: DEMState, dt):
    """True when the next drift would move a particle more than skin/2 from where the
    lists were built (the lists would then miss pairs)."""
    x_new = _half_kick_drift(state, dt)[2]
    disp2 = jnp.sum((x_new - state.x_build) ** 2, axis=-1)
    disp2 = jnp.where(state.particles.active, disp2, 0.0)
    return jnp.max(disp2, initial=0.0) > (0.5 * config.skin) ** 2


def verlet_step(params: DEMParams, config: DEMConfig, geometry, state: DEMState, dt) -> DEMState:
    """One velocity-Verlet step (LIGGGHTS ``nve/sphere`` order).

    Half kick with the stored forces, drift, new forces at the half-step velocities,
    half kick. Masses and inertias are the primary ones times the weight w. The caller
    guarantees the lists are valid for the drift (see :func:`needs_rebuild`).
    """
    return verlet_step_forced(params, config, geometry, state, dt, None)[0]


def verlet_step_forced(params, config: DEMConfig, geometry, state: DEMState, dt, extra_force):
    """:func:`verlet_step` with an extra, state-dependent force.

    Args:
        extra_force: ``None`` or a function ``particles -> (N,3)`` force (N) evaluated,
            like the contact forces, at the drifted positions and half-step velocities
            (e.g. gas drag re-evaluated every DEM step by the coupling).
    Returns:
        ``(state, f_extra)``: the new state (its ``force`` includes ``f_extra``) and the
        (N,3) extra force of this step (zeros when ``extra_force`` is ``None``).
    """
    p = state.particles
    v_half, w_half, x_new, inv_m, inv_i = _half_kick_drift(state, dt)
    p_half = eqx.tree_at(lambda q: (q.x, q.v, q.omega), p, (x_new, v_half, w_half))
    res = total_forces(params, config, geometry, p_half, state.pair_lists, state.wall_lists, dt)
    f_extra = jnp.zeros_like(res.force) if extra_force is None else extra_force(p_half)
    force = res.force + state.external_force + f_extra
    v_new = v_half + 0.5 * dt * force * inv_m
    w_new = w_half + 0.5 * dt * res.torque * inv_i
    p_new = eqx.tree_at(lambda q: (q.v, q.omega), p_half, (v_new, w_new))
    new = DEMState(
        particles=p_new,
        force=force,
        torque=res.torque,
        pair_lists=res.pair_lists,
        wall_lists=res.wall_lists,
        x_build=state.x_build,
        external_force=state.external_force,
        step=state.step + 1,
        time=state.time + dt,
        overflow=state.overflow,
    )
    return new, f_extra


def rebuild_if_needed(config: DEMConfig, geometry, state: DEMState, dt) -> DEMState:
    """Rebuild the lists inside a compiled loop when the next drift needs it."""
    return jax.lax.cond(
        needs_rebuild(config, state, dt), lambda q: rebuild_lists(geometry, q), lambda q: q, state
    )


def advance(params, config: DEMConfig, geometry, state: DEMState, n_steps, dt):
    """Take up to ``n_steps`` steps, stopping early when the lists need a rebuild (or
    the state stopped being finite).

    Returns:
        (state, stopped): ``stopped`` is True when the loop ended because a rebuild is
        due before the next step.
    """
    target = state.step + n_steps

    def cond(s):
        # Stopping at the first non-finite state lets the host report the exact step.
        finite = jnp.isfinite(
            jnp.sum(s.particles.x) + jnp.sum(s.particles.v) + jnp.sum(s.particles.omega)
        )
        return (s.step < target) & finite & ~needs_rebuild(config, s, dt)

    def body(s):
        return verlet_step(params, config, geometry, s, dt)

    state = jax.lax.while_loop(cond, body, state)
    return state, (state.step < target)


def advance_batch(params, config: DEMConfig, geometry, states: DEMState, n_steps, dt):
    """Batched :func:`advance`: all members step together and the whole batch stops as
    soon as any member needs a list rebuild.

    ``vmap(advance)`` would instead freeze each member that needs a rebuild until every
    member has stopped, so the fast members of a sweep idle while the slow ones run on.
    Here the batch stays in lock-step and rebuilds at the union of the members' rebuild
    times (rebuilds are cheap next to idling). ``states.step`` must be equal across
    members, as it is for batches made by ``Simulation.init_batch``.
    """
    step = jax.vmap(verlet_step, in_axes=(0, None, None, 0, None))
    must_rebuild = jax.vmap(needs_rebuild, in_axes=(None, 0, None))
    target = states.step[0] + n_steps

    def cond(s):
        p = s.particles
        finite = jnp.isfinite(jnp.sum(p.x) + jnp.sum(p.v) + jnp.sum(p.omega))
        return (s.step[0] < target) & finite & ~jnp.any(must_rebuild(config, s, dt))

    def body(s):
        return step(params, config, geometry, s, dt)

    states = jax.lax.while_loop(cond, body, states)
    return states, jnp.broadcast_to(states.step[0] < target, states.step.shape)


def rollout(
    params, config: DEMConfig, geometry, state: DEMState, n_steps: int, dt, chunk: int = 100
):
    """Differentiable rollout of ``n_steps`` (static) steps, rebuilding lists in-loop.

    The steps run as ``n_steps // chunk`` checkpointed chunks of ``chunk`` steps (plus a
    remainder), so reverse-mode memory grows with the number of chunks, not steps. A
    list overflow during an in-loop rebuild sets ``state.overflow``; check it on the
    host (:class:`jaxdpi.dem.simulation.Simulation` does) and rerun with larger lists.
    """

    def one(s, _):
        s = rebuild_if_needed(config, geometry, s, dt)
        return verlet_step(params, config, geometry, s, dt), None

    @jax.checkpoint
    def chunk_fn(s, _):
        return jax.lax.scan(one, s, None, length=chunk)[0], None

    n_chunks, rest = divmod(int(n_steps), int(chunk))
    state = refresh_forces(params, config, geometry, state, dt)  # forces for these params
    state = jax.lax.scan(chunk_fn, state, None, length=n_chunks)[0]
    if rest:
        state = jax.lax.scan(one, state, None, length=rest)[0]
    return state
