"""Gradient-based fits of the Hamaker constant to a target DF/FPF (optax), and the
differentiable forward model they use (microscale agglomerate-wall impact).

Forward model (:func:`batch_surrogate`). A batch of agglomerate-wall impacts -- one
member per (agglomerate seed, normal impact speed), seed-major -- is advanced for a
fixed number of steps in ONE compiled, ``vmap``-ed call with ``hamaker = exp(log_a)``
(J), and the batch mean of a smooth surrogate of FPF or DF
(:func:`jaxdpi.metrics.smooth_dispersion`, transition ``width`` in m) is returned.

* The lists are *complete* (:func:`complete_state`: every pair listed, built on the
  host): a microscale rollout then never needs a neighbour-list rebuild -- under
  ``vmap`` a ``lax.cond`` rebuild would run every step -- and building the batch
  compiles nothing.
* Derivatives wrt log A are forward-mode (``jax.jvp``) by default: with one parameter
  the tangent costs about one more forward pass, needs no stored trajectory, and (on
  this 2-core CPU) compiles in ~9 s against ~70 s for reverse mode. Reverse mode
  (``mode='reverse'``, ``jax.checkpoint`` per chunk) is there for many-parameter fits.
  The jvp also gives every member's derivative at once, which is what the
  gradient-variance study (experiments/fit_gradient_variance.py) needs.
* Rolling friction: use ``epsd2`` (or none) in differentiated runs. The default ``cdt``
  torque points along omega_rel / |omega_rel|, which is singular for API at rest on the
  carrier: measured d FPF_s / d ln A = 4.7e7 at 10x A where nothing breaks (epsd2:
  -1.9e-4), with surrogate values equal to 1e-4 (experiments/FIT_NOTES.md).
* The agglomerates are fixed configurations (formed or placed at a reference A); only
  the impact sees exp(log_a). A different A starts the contacts slightly out of
  equilibrium (overlap ~ A^(2/3), about 1 nm at 1e-19 J); the synthetic targets of the
  identifiability test use the same model, so the bias cancels there.

Fit (:func:`fit_hamaker`): minimise (surrogate - target)^2 over log A with an optax
optimiser; the default is a sign-based step (iRprop-, :func:`scale_by_sign_step`)
because the surrogate saturates far from the answer (10x A: nothing breaks; 0.1x A:
everything does) so the derivative's size spans decades while its sign carries the
information, and the step halves at each crossing (a bisection once bracketed). Adam
is available ('adam'). The slope is by default the smoothed-in-parameter central
difference (:func:`smoothed_surrogate`, h = 0.2 in ln A, 3 forward runs); the jvp
tangent (``mode='forward'``, 2.7-3.2 forward runs) agrees with it in short windows but
has sign wiggles that stall a fit in larger batches. For comparison
:func:`bracket_root` solves surrogate(log A) = target by Brent's method on a bracket,
with evaluations counted in the same forward-run equivalents (experiments/FIT_NOTES.md
has the measurements).

Pure core: no file I/O (the ``jaxdpi fit`` command writes the results).
"""

from __future__ import annotations

import functools
import math
import time
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxdpi import metrics
from jaxdpi.dem import DEMConfig, DEMParams, PlaneWall, check_time_step, integrate
from jaxdpi.dem.neighbors import PairList, WallList
from jaxdpi.scenarios import _batch
from jaxdpi.scenarios.agglomerate import AgglomerateSpec, formation_params, insert_api
from jaxdpi.scenarios.impact import ImpactSpec, wall_impact_particles

QUANTITIES = ("fpf", "df")
MODES = ("forward", "reverse")  # derivative modes of batch_surrogate
FIT_MODES = MODES + ("smoothed",)  # fit_hamaker also takes the smoothed-in-parameter FD
# Measured cost of one value+derivative call in forward-run equivalents (jvp / plain
# forward wall time: 2.3-3.2 measured for 2-8 members x 1000-2000 steps on the 2-core CPU, see
# experiments/FIT_NOTES.md). Used only to report the fit's cost; :func:`fit_hamaker`
# also returns the measured wall time.
JVP_COST = 2.7


class ImpactBatch(NamedTuple):
    """A batch of agglomerate-wall impacts ready for :func:`batch_surrogate`.

    Attributes:
        states: stacked ``DEMState`` with leading axis B = len(seeds) * len(speeds)
            (seed-major: member b is seed b // len(speeds), speed b % len(speeds)).
        params: unbatched ``DEMParams`` (gravity off); the fit replaces ``hamaker``.
        walls: the wall z = 0 (no particle-wall cohesion, as in the paper).
        config: ``DEMConfig`` (static). dt: time step (s).
        radius: (N,) m. species: (N,) int. primaries: (N,) primaries per particle.
        seed: (B,) agglomerate index. speed: (B,) normal impact speed (m/s).
    """

    states: integrate.DEMState
    params: DEMParams
    walls: tuple
    config: DEMConfig
    dt: float
    radius: jnp.ndarray
    species: jnp.ndarray
    primaries: jnp.ndarray
    seed: np.ndarray
    speed: np.ndarray


def equilibrium_overlap(spec: AgglomerateSpec, params: DEMParams) -> float:
    """API-carrier overlap (m) where the Hertz spring balances the saturated van der
    Waals pull A R*/(6 s_min^2) (docs/physics.md §2–3; weights cancel)."""
    rc, ra = spec.carrier_radius, spec.sim_api_radius
    r_star = rc * ra / (rc + ra)
    young = np.asarray(params.young, float)
    nu = np.asarray(params.poisson, float)
    y_star = 1.0 / ((1 - nu[0] ** 2) / young[0] + (1 - nu[1] ** 2) / young[1])
    pull = float(params.hamaker) * r_star / (6.0 * float(params.s_min) ** 2)
    return float((pull / (4.0 / 3.0 * y_star * math.sqrt(r_star))) ** (2.0 / 3.0))


def placed_agglomerates(spec: AgglomerateSpec, seeds, params: DEMParams | None = None):
    """Fast stand-in for :func:`form_agglomerates`: API at random directions
    (random sequential addition, seeded like the formation), each at the equilibrium
    overlap with the carrier, at rest. No DEM run (formation costs ~1 min of compile
    and run on a 2-core CPU); the landing of the real protocol is radial, so the
    directions are statistically the same.

    Args:
        spec: AgglomerateSpec. seeds: iterable of int seeds.
        params: DEMParams for the overlap (default the paper's Table 2).

    Returns:
        (S, n_sim, 3) API centres relative to the carrier (m).
    """
    params = formation_params(params)
    delta = equilibrium_overlap(spec, params)
    reach = spec.carrier_radius + spec.sim_api_radius
    out = []
    for s in np.atleast_1d(np.asarray(seeds, np.int64)):
        rng = np.random.default_rng(int(s))
        pos = insert_api(rng, spec.n_sim, spec.carrier_radius, spec.sim_api_radius, (0.0, 0.0))
        out.append(pos * (reach - delta) / reach)
    return np.stack(out)


def complete_state(particles, config: DEMConfig, walls) -> integrate.DEMState:
    """A ``DEMState`` whose lists hold *every* pair of each interacting species pair and
    every particle for each wall, built on the host (numpy, nothing to compile).

    The force kernel masks pairs beyond contact / cohesion range itself, so complete
    lists are always valid: a rollout never needs a rebuild (and never a ``lax.cond``
    that ``vmap`` would turn into a rebuild every step). O(N^2) pairs: for microscale
    systems (an agglomerate of a few hundred particles at most). Forces are zero here;
    :func:`rollout` computes them for its parameters first.
    """
    species = np.asarray(particles.species)
    n = species.shape[0]
    reach = config.cohesion_range if config.cohesion else 0.0
    lists = []
    for a, b in config.interactions:
        sa, sb = (b, a) if a < b else (a, b)  # query = the smaller (API) species
        query, target = np.flatnonzero(species == sa), np.flatnonzero(species == sb)
        half = sa == sb
        gi, gj = np.meshgrid(query, target, indexing="ij")
        keep = gi < gj if half else gi != gj
        gi, gj = gi[keep], gj[keep]
        if gi.size == 0:
            continue
        order = np.lexsort((gj, gi))
        p = gi.size
        lists.append(
            PairList(
                i=jnp.asarray(gi[order], jnp.int32),
                j=jnp.asarray(gj[order], jnp.int32),
                xi=jnp.zeros((p, 3)),
                roll=jnp.zeros((p, 3)),
                count=jnp.asarray(p, jnp.int32),
                max_occupancy=jnp.zeros((), jnp.int32),
                query=jnp.asarray(query, jnp.int32),
                target=jnp.asarray(target, jnp.int32),
                capacity=p,
                half=bool(half),
                method="brute",
                cell_size=1.0,
                per_column=1,
                reach=float(reach),
                skin=float(config.skin),
                species_i=int(sa),
                species_j=int(sb),
                name=f"{sa}-{sb}",
            )
        )
    wall_lists = tuple(
        WallList(
            idx=jnp.arange(n, dtype=jnp.int32),
            xi=jnp.zeros((n, 3)),
            roll=jnp.zeros((n, 3)),
            count=jnp.asarray(n, jnp.int32),
            capacity=n,
            reach=float(config.cohesion_range if w.cohesive else 0.0),
            skin=float(config.skin),
        )
        for w in walls
    )
    zeros = jnp.zeros((n, 3))
    return integrate.DEMState(
        particles=particles,
        force=zeros,
        torque=zeros,
        pair_lists=tuple(lists),
        wall_lists=wall_lists,
        x_build=particles.x,
        external_force=zeros,
        step=jnp.zeros((), jnp.int64),
        time=jnp.zeros(()),
        overflow=jnp.zeros((), bool),
    )


def impact_batch(
    spec: AgglomerateSpec,
    api_positions,
    speeds,
    params: DEMParams | None = None,
    *,
    approach_time: float = 0.2e-6,
    dt: float = 2e-9,
    config: DEMConfig | None = None,
) -> ImpactBatch:
    """Stacked initial states of agglomerate-wall impacts at 90 deg (complete lists).

    Args:
        spec: AgglomerateSpec. api_positions: (S, n_sim, 3) API centres relative to the
            carrier (m) (``Formed.api_positions`` or :func:`placed_agglomerates`).
        speeds: (V,) normal impact speeds (m/s), > 0.
        params: DEMParams (gravity removed; default Table 2).
        approach_time: start to first contact (s). dt: time step (s), checked against
            the Hertz contact time at the largest speed.
        config: DEMConfig (default: cohesion on, all species pairs).

    Returns:
        :class:`ImpactBatch` with B = S * V members (seed-major).
    """
    pos = np.asarray(api_positions, float)
    pos = pos[None] if pos.ndim == 2 else pos
    speeds = np.atleast_1d(np.asarray(speeds, float))
    if speeds.size == 0 or np.any(~np.isfinite(speeds)) or np.any(speeds <= 0):
        raise ValueError(f"speeds (normal impact speeds, m/s) must be > 0, got {speeds.tolist()}")
    params = formation_params(params)
    config = DEMConfig() if config is None else config
    imp = ImpactSpec(approach_time=approach_time, dt=dt)
    members = [wall_impact_particles(spec, imp, p, float(v)) for p in pos for v in speeds]
    walls = (PlaneWall((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), cohesive=False),)
    check_time_step(float(dt), members[0], params, float(speeds.max()))
    one = members[0]
    return ImpactBatch(
        states=_batch.stack([complete_state(m, config, walls) for m in members]),
        params=params,
        walls=walls,
        config=config,
        dt=float(dt),
        radius=one.radius,
        species=one.species,
        primaries=jnp.asarray(spec.primaries()),
        seed=np.repeat(np.arange(pos.shape[0]), speeds.size),
        speed=np.tile(speeds, pos.shape[0]),
    )


def with_log_hamaker(params: DEMParams, log_a) -> DEMParams:
    """``params`` with hamaker = exp(log_a) (log_a: natural log of A in J)."""
    return eqx.tree_at(lambda p: p.hamaker, params, jnp.exp(jnp.asarray(log_a, jnp.float64)))


def rollout(params, config: DEMConfig, walls, state, n_steps: int, dt, chunk: int = 100):
    """``n_steps`` velocity-Verlet steps from ``state`` (complete lists: no rebuilds),
    as ``jax.checkpoint``-ed blocks of ``chunk`` steps (reverse-mode memory grows with
    n_steps / chunk; forward mode stores nothing). Pure: jit/vmap/jvp/grad-able."""

    def one(s, _):
        return integrate.verlet_step(params, config, walls, s, dt), None

    @jax.checkpoint
    def block(s, _):
        return jax.lax.scan(one, s, None, length=chunk)[0], None

    n_chunks, rest = divmod(int(n_steps), int(chunk))
    state = integrate.refresh_forces(params, config, walls, state, dt)
    state = jax.lax.scan(block, state, None, length=n_chunks)[0]
    if rest:
        state = jax.lax.scan(one, state, None, length=rest)[0]
    return state


def _members(log_a, params, walls, states, radius, species, primaries, width, smooth, *, static):
    """(B,) per-member surrogate and a non-finite flag; ``static`` = the static settings."""
    config, dt, n_steps, chunk, quantity = static
    p = with_log_hamaker(params, log_a)
    out = jax.vmap(lambda s: rollout(p, config, walls, s, n_steps, dt, chunk))(states)
    offset, link_gap, cutoff = smooth

    def surrogate(x):
        d = metrics.smooth_dispersion(
            x, radius, species, primaries, width, None, link_gap, cutoff, offset
        )
        return d.fpf if quantity == "fpf" else d.df

    return jax.vmap(surrogate)(out.particles.x), jnp.any(~jnp.isfinite(out.particles.x))


@functools.partial(jax.jit, static_argnames=("static",))
def _value(log_a, params, walls, states, radius, species, primaries, width, smooth, *, static):
    return _members(
        log_a, params, walls, states, radius, species, primaries, width, smooth, static=static
    )


@functools.partial(jax.jit, static_argnames=("static",))
def _value_jvp(log_a, params, walls, states, radius, species, primaries, width, smooth, *, static):
    def f(a):
        return _members(
            a, params, walls, states, radius, species, primaries, width, smooth, static=static
        )

    (vals, bad), (dvals, _) = jax.jvp(f, (log_a,), (jnp.ones_like(log_a),))
    return vals, bad, dvals


@functools.partial(jax.jit, static_argnames=("static",))
def _value_vjp(log_a, params, walls, states, radius, species, primaries, width, smooth, *, static):
    def f(a):
        vals, bad = _members(
            a, params, walls, states, radius, species, primaries, width, smooth, static=static
        )
        return jnp.mean(vals), (vals, bad)

    (_, (vals, bad)), g = jax.value_and_grad(f, has_aux=True)(log_a)
    return vals, bad, g


class Surrogate(NamedTuple):
    """Batch-mean surrogate and its derivative.

    Attributes:
        value: () batch mean. members: (B,) per member.
        grad: () d value / d log A (nan if not asked). member_grads: (B,) per member
            (forward mode only; nan otherwise).
    """

    value: float
    members: np.ndarray
    grad: float
    member_grads: np.ndarray


def _check_quantity(quantity, mode="forward"):
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity must be one of {QUANTITIES}, got {quantity!r}")
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")


def batch_surrogate(
    batch: ImpactBatch,
    log_a,
    n_steps: int,
    *,
    width: float,
    quantity: str = "fpf",
    offset: float = 4.0,
    link_gap: float = metrics.LINK_GAP,
    cutoff: float = metrics.DEFAULT_CUTOFF,
    derivative: str | None = "forward",
    chunk: int = 100,
) -> Surrogate:
    """The batch-mean smooth FPF (or DF) after ``n_steps`` steps at A = exp(log_a).

    One compiled call runs the whole batch (``vmap``); calls with new ``log_a``,
    ``width``, offsets or states of the same shapes do not recompile.

    Args:
        batch: :class:`ImpactBatch`. log_a: natural log of the Hamaker constant (J).
        n_steps: steps (static; n_steps * dt is the window, s).
        width: surrogate transition width (m). quantity: 'fpf' or 'df'.
        offset, link_gap, cutoff: see :func:`jaxdpi.metrics.smooth_dispersion`.
        derivative: 'forward' (jvp: value, batch and per-member derivatives),
            'reverse' (grad of the batch mean) or None (value only).
        chunk: steps per checkpointed block (reverse-mode memory ~ n_steps / chunk).

    Returns:
        :class:`Surrogate`.

    Raises:
        FloatingPointError if the rollout produced non-finite positions.
    """
    _check_quantity(quantity, derivative or "forward")
    if not width > 0:
        raise ValueError(f"width (surrogate transition, m) must be > 0, got {width}")
    static = (batch.config, batch.dt, int(n_steps), int(min(chunk, n_steps)), quantity)
    args = (
        jnp.asarray(log_a, jnp.float64),
        batch.params,
        batch.walls,
        batch.states,
        batch.radius,
        batch.species,
        batch.primaries,
        jnp.asarray(width, jnp.float64),
        tuple(jnp.asarray(v, jnp.float64) for v in (offset, link_gap, cutoff)),
    )
    nan = float("nan")
    b = batch.seed.shape[0]
    if derivative is None:
        vals, bad = _value(*args, static=static)
        grad, mgrad = nan, np.full(b, nan)
    elif derivative == "forward":
        vals, bad, dvals = _value_jvp(*args, static=static)
        mgrad = np.asarray(dvals)
        grad = float(np.mean(mgrad))
    else:
        vals, bad, g = _value_vjp(*args, static=static)
        grad, mgrad = float(g), np.full(b, nan)
    if bool(np.any(np.asarray(bad))):
        raise FloatingPointError(
            f"non-finite positions after {n_steps} steps at A = {math.exp(float(log_a)):.3g} J"
        )
    vals = np.asarray(vals)
    return Surrogate(float(np.mean(vals)), vals, grad, mgrad)


def smoothed_surrogate(
    batch: ImpactBatch, log_a, n_steps: int, *, width: float, h: float = 0.2, **kw
) -> Surrogate:
    """Value at ln A and smoothed-in-parameter slope from forward runs at ln A and ln A +- h.

    The slope (s(ln A + h) - s(ln A - h)) / 2h is that (to O(h^2)) of the surrogate
    averaged over a box of half-width h in ln A. Unlike the tangent it sees the jumps of
    a count-like surrogate (narrow width, long window), where the tangent is ~0, and it
    averages out sign wiggles of the tangent on scales below h (measured:
    experiments/FIT_NOTES.md). The value is the unsmoothed s(ln A), so a fit's root is
    that of the surrogate itself, not of its smoothed version (which moved it by 4 % at
    h = 0.2 in a measurement). Cost: 3 forward runs (a jvp costs 2.7-3.1).
    Per-member values and slopes are returned too.
    """
    if not h > 0:
        raise ValueError(f"h (half-step in ln A) must be > 0, got {h}")
    mid = batch_surrogate(batch, log_a, n_steps, width=width, derivative=None, **kw)
    up = batch_surrogate(batch, log_a + h, n_steps, width=width, derivative=None, **kw)
    dn = batch_surrogate(batch, log_a - h, n_steps, width=width, derivative=None, **kw)
    mgrad = (up.members - dn.members) / (2.0 * h)
    return Surrogate(mid.value, mid.members, float(np.mean(mgrad)), mgrad)


# ------------------------------------------------------------------------------ fits
OPTIMIZERS = ("rprop", "adam")


class SignStepState(NamedTuple):
    """State of :func:`scale_by_sign_step`: step (per leaf, in parameter units) and the
    previous gradient (zeroed after a sign change)."""

    step: jax.Array
    prev: jax.Array


def scale_by_sign_step(
    initial_step: float, eta_plus: float = 1.2, eta_minus: float = 0.5, min_step=1e-8, max_step=2.0
) -> optax.GradientTransformation:
    """iRprop- (Igel & Huesken 2000) as an optax transformation: each parameter moves by
    its own step against the gradient's *sign*; the step grows by ``eta_plus`` while the
    sign holds and shrinks by ``eta_minus`` (no move that iteration) when it flips.

    Why for log A: the surrogate saturates at both ends of the range, so the gradient's
    size spans decades (measured 1e-4 .. 0.3 per e-fold; a singular contact can add
    1e7) while its sign is what carries the information; after the first overshoot the
    step halves at every crossing, i.e. a bisection, so ``step < xtol`` is a meaningful
    stopping rule. (optax 0.2.9's ``rprop`` applies each step one iteration late.)
    """

    def init(params):
        return SignStepState(
            jax.tree.map(lambda p: jnp.full_like(p, initial_step), params),
            jax.tree.map(jnp.zeros_like, params),
        )

    def update(grads, state, params=None):
        del params
        prod = jax.tree.map(lambda g, q: g * q, grads, state.prev)
        step = jax.tree.map(
            lambda s, pr: jnp.clip(
                jnp.where(pr > 0, s * eta_plus, jnp.where(pr < 0, s * eta_minus, s)),
                min_step,
                max_step,
            ),
            state.step,
            prod,
        )
        g_eff = jax.tree.map(lambda g, pr: jnp.where(pr < 0, 0.0, g), grads, prod)
        updates = jax.tree.map(lambda s, g: -s * jnp.sign(g), step, g_eff)
        return updates, SignStepState(step, g_eff)

    return optax.GradientTransformation(init, update)


def make_optimizer(name: str, learning_rate: float) -> optax.GradientTransformation:
    """'rprop': :func:`scale_by_sign_step` with initial step ``learning_rate`` (log A);
    'adam': ``optax.adam(learning_rate)``."""
    if name == "rprop":
        return scale_by_sign_step(learning_rate)
    if name == "adam":
        return optax.adam(learning_rate)
    raise ValueError(f"optimizer must be one of {OPTIMIZERS}, got {name!r}")


class FitResult(NamedTuple):
    """Outcome of :func:`fit_hamaker`.

    Attributes:
        log_a: fitted natural log of A (J). hamaker: exp(log_a) (J).
        converged: the stopping rule held before ``max_iter``.
        iterations: optimiser steps. evaluations: value+derivative calls made (a step
            that does not move, as the sign step's after a crossing, reuses the last).
        forward_equivalents: evaluations x the cost of one call in forward runs
            (``JVP_COST`` forward mode, 3 reverse mode, 3 smoothed).
        seconds: wall time (s) of the calls (compile included in the first).
        history: dict of (iterations,) arrays 'log_a', 'value', 'grad', 'loss'.
    """

    log_a: float
    hamaker: float
    converged: bool
    iterations: int
    evaluations: int
    forward_equivalents: float
    seconds: float
    history: dict


def fit_hamaker(
    batch: ImpactBatch,
    target: float,
    n_steps: int,
    *,
    log_a0: float,
    width: float,
    quantity: str = "fpf",
    optimizer: str | optax.GradientTransformation = "rprop",
    learning_rate: float = 0.5,
    max_iter: int = 60,
    xtol: float = 0.01,
    patience: int = 2,
    mode: str = "smoothed",
    smoothing: float = 0.2,
    callback=None,
    **surrogate_kw,
) -> FitResult:
    """Fit log A so that the batch-mean surrogate matches ``target``.

    Minimises (surrogate(log A) - target)^2 over log A with an optax optimiser (default
    :func:`scale_by_sign_step`, see there for why; 'adam' or any optax transformation
    also work). Stops when the iterate moved less than ``xtol`` in log A (A by ~xtol
    relative) at ``patience`` consecutive iterations. Each iteration is one compiled
    value+derivative call over the whole batch (:func:`batch_surrogate`).

    Args:
        batch: :class:`ImpactBatch`. target: target surrogate value in [0, 1].
        n_steps: rollout steps (window n_steps * dt, s). log_a0: start, ln(A/J).
        width: surrogate width (m). quantity: 'fpf' or 'df'.
        optimizer: 'rprop', 'adam' or an ``optax.GradientTransformation``.
        learning_rate: initial step (rprop) or Adam step size, in log A.
        max_iter: largest number of iterations. xtol, patience: stopping rule.
        mode: 'smoothed' (default, :func:`smoothed_surrogate`: forward runs at ln A and
            ln A +- ``smoothing``), 'forward' (jvp tangent) or 'reverse' (grad). The
            tangent works in short windows but stalls on its sign wiggles in larger
            batches and is ~0 or chaotic in long windows; the smoothed slope recovered
            A_true in every measured case at the same cost (experiments/FIT_NOTES.md).
        smoothing: half-step h in ln A of the 'smoothed' mode.
        callback: called as callback(k, log_a, value, grad, loss) after each call.
        surrogate_kw: offset, link_gap, cutoff, chunk for :func:`batch_surrogate`.

    Returns:
        :class:`FitResult`.
    """
    if mode not in FIT_MODES:
        raise ValueError(f"mode must be one of {FIT_MODES}, got {mode!r}")
    _check_quantity(quantity)
    if mode == "smoothed" and not smoothing > 0:
        raise ValueError(f"smoothing (half-step in ln A) must be > 0, got {smoothing}")
    if not 0.0 <= float(target) <= 1.0:
        raise ValueError(f"target (surrogate {quantity}) must be in [0, 1], got {target}")
    if isinstance(optimizer, str):
        optimizer = make_optimizer(optimizer, learning_rate)
    x = jnp.asarray(float(log_a0), jnp.float64)
    opt_state = optimizer.init(x)
    hist = {"log_a": [], "value": [], "grad": [], "loss": []}
    quiet, converged, t0 = 0, False, time.perf_counter()
    s, at, evaluations = None, None, 0
    for k in range(int(max_iter)):
        if at is None or float(x) != at:  # a step that did not move (sign step) costs nothing
            if mode == "smoothed":
                s = smoothed_surrogate(
                    batch, x, n_steps, width=width, quantity=quantity, h=smoothing, **surrogate_kw
                )
            else:
                s = batch_surrogate(
                    batch,
                    x,
                    n_steps,
                    width=width,
                    quantity=quantity,
                    derivative=mode,
                    **surrogate_kw,
                )
            at, evaluations = float(x), evaluations + 1
        resid = s.value - float(target)
        loss, g = resid**2, 2.0 * resid * s.grad
        for key, v in zip(hist, (float(x), s.value, s.grad, loss)):
            hist[key].append(v)
        if callback is not None:
            callback(k, float(x), s.value, s.grad, loss)
        updates, opt_state = optimizer.update(jnp.asarray(g), opt_state, x)
        x_new = optax.apply_updates(x, updates)
        quiet = quiet + 1 if abs(float(x_new - x)) < xtol else 0
        x = x_new
        if quiet >= patience:
            converged = True
            break
    per_call = {"forward": JVP_COST, "reverse": 3.0, "smoothed": 3.0}[mode]
    return FitResult(
        log_a=float(x),
        hamaker=float(np.exp(float(x))),
        converged=converged,
        iterations=len(hist["loss"]),
        evaluations=evaluations,
        forward_equivalents=evaluations * per_call,
        seconds=time.perf_counter() - t0,
        history={key: np.asarray(v) for key, v in hist.items()},
    )


class RootResult(NamedTuple):
    """Outcome of :func:`bracket_root`: log_a (ln J), hamaker (J), evaluations
    (forward runs, each one forward-run equivalent), values ((evaluations,) surrogate),
    points ((evaluations,) log A)."""

    log_a: float
    hamaker: float
    evaluations: int
    values: np.ndarray
    points: np.ndarray


def bracket_root(
    batch: ImpactBatch,
    target: float,
    n_steps: int,
    *,
    bracket: tuple[float, float],
    width: float,
    quantity: str = "fpf",
    xtol: float = 0.005,
    **surrogate_kw,
) -> RootResult:
    """Solve surrogate(log A) = target by Brent's method (scipy.optimize.brentq) on
    ``bracket`` = (lo, hi) in ln(A/J), forward runs only, to ``xtol`` in log A.

    Raises:
        ValueError if the bracket does not straddle the target.
    """
    _check_quantity(quantity)

    def value(log_a):
        return batch_surrogate(
            batch, log_a, n_steps, width=width, quantity=quantity, derivative=None, **surrogate_kw
        ).value

    return solve_bracketed(value, target, bracket=bracket, xtol=xtol)


def solve_bracketed(value, target: float, *, bracket: tuple[float, float], xtol: float):
    """Solve ``value(log_a) = target`` by Brent's method (scipy.optimize.brentq) on
    ``bracket`` = (lo, hi) in ln(A/J), to ``xtol`` in ln A.

    ``value`` is any forward model ``float -> float`` (one evaluation per distinct log A:
    repeated points are answered from a cache, so ``evaluations`` counts forward runs).
    A forward model that is a count (a step function of A) is solved to a point of its
    step where it crosses the target.

    Raises:
        ValueError if the bracket does not straddle the target.
    """
    from scipy.optimize import brentq

    points, values = [], []
    cache: dict[float, float] = {}

    def f(log_a):
        log_a = float(log_a)
        if log_a not in cache:
            v = float(value(log_a))
            points.append(log_a)
            values.append(v)
            cache[log_a] = v - float(target)
        return cache[log_a]

    lo, hi = (float(v) for v in bracket)
    f_lo, f_hi = f(lo), f(hi)
    if f_lo * f_hi > 0:
        raise ValueError(
            f"bracket [{math.exp(lo):.3g}, {math.exp(hi):.3g}] J does not straddle the target "
            f"{target} (values {values[0]:.4g} and {values[1]:.4g})"
        )
    root = lo if f_lo == 0 else hi if f_hi == 0 else brentq(f, lo, hi, xtol=xtol)
    return RootResult(
        log_a=float(root),
        hamaker=float(np.exp(root)),
        evaluations=len(points),
        values=np.asarray(values),
        points=np.asarray(points),
    )


def root_uncertainty(points, means, stds, n_seeds: int, log_a: float) -> dict:
    """Seed-scatter uncertainty of a root of a seed-averaged forward model.

    The local slope is the secant between the evaluated points nearest ``log_a`` on
    either side where the mean differs (points on one side only: the two nearest), and
    the scatter is the sample standard deviation across seeds at the evaluated point
    nearest the root; then delta ln A = sigma / (|slope| sqrt(n_seeds)).

    Args:
        points: (m,) evaluated ln(A/J). means, stds: (m,) seed mean and sample std there.
        n_seeds: seeds per evaluation. log_a: the root.
    Returns:
        dict with ``slope_per_lnA``, ``sigma`` and ``delta_log_a`` (NaN where undefined:
        one seed, or a flat secant).
    """
    x, m, s = (np.asarray(a, float) for a in (points, means, stds))
    order = np.argsort(np.abs(x - log_a))
    below = [i for i in order if x[i] <= log_a]
    above = [i for i in order if x[i] > log_a]
    pair = None
    for i in below:
        for j in above:
            if m[i] != m[j]:
                pair = (i, j)
                break
        if pair:
            break
    if pair is None and len(order) >= 2:
        pair = (order[0], order[1])
    slope = float("nan")
    if pair is not None and x[pair[1]] != x[pair[0]]:
        slope = float((m[pair[1]] - m[pair[0]]) / (x[pair[1]] - x[pair[0]]))
    sigma = float(s[order[0]]) if n_seeds >= 2 else float("nan")
    delta = (
        sigma / (abs(slope) * math.sqrt(n_seeds))
        if slope and math.isfinite(slope)
        else float("nan")
    )
    return {"slope_per_lnA": slope, "sigma": sigma, "delta_log_a": float(delta)}


__all__ = [
    "FitResult",
    "ImpactBatch",
    "RootResult",
    "Surrogate",
    "batch_surrogate",
    "bracket_root",
    "complete_state",
    "equilibrium_overlap",
    "fit_hamaker",
    "make_optimizer",
    "scale_by_sign_step",
    "smoothed_surrogate",
    "solve_bracketed",
    "root_uncertainty",
    "impact_batch",
    "placed_agglomerates",
    "rollout",
    "with_log_hamaker",
]
