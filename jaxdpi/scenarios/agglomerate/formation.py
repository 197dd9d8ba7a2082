"""Agglomerate formation and re-settling: the protocol in :mod:`jaxdpi.scenarios.agglomerate`.

:func:`form_agglomerates` runs steps 1-4 (insertion, landing, settling, check and
quench) for a batch of seeds; :func:`resettle_agglomerates` runs steps 3-4 from given
positions under other contact parameters. :class:`Formed` is what both return.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi import materials as mat
from jaxdpi import metrics
from jaxdpi.dem import (
    DEMConfig,
    DEMParams,
    Simulation,
    broadcast_params,
    check_time_step,
)
from jaxdpi.scenarios import _batch
from jaxdpi.scenarios.agglomerate.spec import (
    AgglomerateSpec,
    agglomerate_particles,
    check_monolayer,
    insert_api,
)


class Formed(NamedTuple):
    """Formed agglomerates of one spec.

    Attributes:
        api_positions: (B, n_sim, 3) API centres relative to the carrier (m).
        seeds: (B,) seeds. stats: dict of (B,) arrays: 'attached' fraction,
            'api_carrier_contacts', 'api_api_contacts', 'mean_overlap' (m),
            'max_api_ke' (J), 'landing_steps'.
    """

    api_positions: np.ndarray
    seeds: np.ndarray
    stats: dict


def formation_params(params: DEMParams | None = None) -> DEMParams:
    """The paper's Table 2 parameters without gravity (microscale tests)."""
    if params is None:
        return DEMParams.create(gravity=(0.0, 0.0, 0.0))
    return eqx.tree_at(lambda p: p.gravity, params, jnp.zeros(3))


def contact_stats(x, radius, species, link_gap=metrics.LINK_GAP):
    """Per-configuration contact statistics of an agglomerate (host numpy).

    Args: x (N,3) m, radius (N,) m, species (N,).

    Returns:
        dict: 'attached' (fraction of API in the carrier's cluster), 'api_carrier_contacts',
        'api_api_contacts', 'mean_overlap' (m, over API-carrier contacts).
    """
    gap = np.asarray(metrics.pair_gaps(jnp.asarray(x), jnp.asarray(radius)))
    api = np.asarray(species) == mat.API
    car = ~api
    touch = gap < link_gap
    ac = touch[np.ix_(api, car)]
    aa = np.triu(touch[np.ix_(api, api)], 1)
    labels = np.asarray(metrics.cluster_labels(jnp.asarray(x), jnp.asarray(radius)))
    carrier_labels = set(labels[car].tolist())
    attached = np.mean([labels[k] in carrier_labels for k in np.flatnonzero(api)])
    overl = -gap[np.ix_(api, car)][ac]
    return {
        "attached": float(attached),
        "api_carrier_contacts": int(ac.sum()),
        "api_api_contacts": int(aa.sum()),
        "mean_overlap": float(overl.mean()) if overl.size else 0.0,
    }


def separation_work(params: DEMParams, spec: AgglomerateSpec) -> float:
    """A R*/(6 s_min): work (J) to pull one API off the carrier (Hamaker, saturated)."""
    rc, ra = spec.carrier_radius, spec.sim_api_radius
    r_star = rc * ra / (rc + ra)
    return float(params.hamaker) * r_star / (6.0 * float(params.s_min)) * spec.weight


@functools.lru_cache(maxsize=16)
def _formation_simulation(spec: AgglomerateSpec, config: DEMConfig, dt: float) -> Simulation:
    # Cached so repeated formations of one layout reuse the compiled programs.
    dummy = agglomerate_particles(
        spec,
        insert_api(
            np.random.default_rng(0),
            spec.n_sim,
            spec.carrier_radius,
            spec.sim_api_radius,
            (2e-9, 20e-9),
        ),
    )
    return _batch.BatchSimulation(dummy, formation_params(), config=config, dt=dt, max_speed=0.1)


@functools.lru_cache(maxsize=16)
def _loose_fraction_fn(spec: AgglomerateSpec):
    # jit(vmap) over configurations (B, N, 3) -> (B,) fraction of API not attached.
    p = agglomerate_particles(spec, np.zeros((spec.n_sim, 3)))
    return jax.jit(
        jax.vmap(lambda x: metrics.dispersion(x, p.radius, p.species, jnp.ones_like(p.radius)).df)
    )


def form_agglomerates(
    spec: AgglomerateSpec,
    seeds,
    params: DEMParams | None = None,
    *,
    insert_gap=(2e-9, 20e-9),
    dt=2e-9,
    damping_rate=2e6,
    damping_time=4e-6,
    check_every=500,
    max_landing_time=2e-3,
    ke_tolerance=1e-3,
    max_settle_rounds=5,
    config: DEMConfig | None = None,
    progress=False,
) -> Formed:
    """Form one agglomerate per seed, all seeds in one batched DEM call.

    Args:
        spec: AgglomerateSpec. seeds: iterable of int seeds.
        params: DEMParams (gravity is removed); default the paper's Table 2.
        insert_gap: (lo, hi) insertion gap range (m); see the module docstring.
        dt: time step (s). damping_rate: settling damping (1/s; 0 = none).
        damping_time: settling duration (s). check_every: steps between attachment checks.
        max_landing_time: give up (RuntimeError) if not all API attached by then (s).
        ke_tolerance: kinetic-energy criterion, fraction of :func:`separation_work`.
        max_settle_rounds: settling is repeated (damping_time each) until the criterion
            holds, at most this many times; then RuntimeError.
        config: DEMConfig (default: cohesion on, skin 0.5 um).

    Returns:
        :class:`Formed` (positions relative to the carrier, quenched).
    """
    seeds = np.atleast_1d(np.asarray(seeds, dtype=np.int64))
    check_monolayer(spec)
    params = formation_params(params)
    config = DEMConfig() if config is None else config
    pos = [
        insert_api(
            np.random.default_rng(int(s)),
            spec.n_sim,
            spec.carrier_radius,
            spec.sim_api_radius,
            insert_gap,
        )
        for s in seeds
    ]
    plist = [agglomerate_particles(spec, p) for p in pos]
    sim = _formation_simulation(spec, config, float(dt))
    check_time_step(float(dt), plist[0], params, 0.1)
    b = len(seeds)
    pb = broadcast_params(params, b)
    st = _batch.init_batch(sim, plist, pb)
    radius, species = plist[0].radius, plist[0].species
    attached_fn = _loose_fraction_fn(spec)
    landing = np.zeros(b, np.int64)
    max_steps = int(round(max_landing_time / dt))
    from jaxdpi.runner.progress import Progress

    with Progress(max_steps, "forming", enabled=progress) as bar:
        while True:
            df = np.asarray(attached_fn(st.particles.x))
            steps = np.asarray(st.step)
            landing = np.where((df == 0) & (landing == 0), steps, landing)
            if np.all(df == 0):
                break
            if steps.max() >= max_steps:
                raise RuntimeError(
                    f"agglomerate formation: {int(np.sum(df > 0))} of {b} agglomerates still had loose "
                    f"API after max_landing_time={max_landing_time} s; move insert_gap closer"
                )
            st = sim.run_batch(st, check_every, pb)
            bar.update(int(steps.max()))
    n_damp = int(round(damping_time / dt))
    p0 = plist[0]
    w_sep = separation_work(params, spec)
    api = np.asarray(species) == mat.API
    # Settle: damp for damping_time, repeated (at most max_settle_rounds times) until the
    # kinetic-energy criterion holds for every member.
    for _ in range(max(1, int(max_settle_rounds))):
        if n_damp and damping_rate > 0:
            st = _batch.damped_run_batch(sim, st, pb, n_damp, damping_rate)
        max_ke = _max_api_kinetic_energy(st, p0, api)
        if np.all(max_ke <= ke_tolerance * w_sep):
            break
    x = np.asarray(st.particles.x)
    stats = [contact_stats(x[k], np.asarray(radius), np.asarray(species)) for k in range(b)]
    bad = [k for k in range(b) if stats[k]["attached"] < 1.0 or max_ke[k] > ke_tolerance * w_sep]
    if bad:
        k = bad[0]
        raise RuntimeError(
            f"agglomerate formation (seed {int(seeds[k])}) did not settle: attached fraction "
            f"{stats[k]['attached']:.3f}, largest API kinetic energy {max_ke[k]:.3g} J "
            f"(tolerance {ke_tolerance * w_sep:.3g} J); raise damping_time"
        )
    out_stats = {key: np.array([s[key] for s in stats]) for key in stats[0]}
    out_stats["max_api_ke"] = max_ke
    out_stats["landing_steps"] = landing
    return Formed(x[:, 1:] - x[:, :1], seeds, out_stats)


def resettle_agglomerates(
    spec: AgglomerateSpec,
    api_positions,
    params: DEMParams,
    *,
    dt=2e-9,
    damping_rate=2e6,
    damping_time=4e-6,
    ke_tolerance=1e-3,
    max_settle_rounds=5,
    config: DEMConfig | None = None,
) -> Formed:
    """Re-equilibrate formed agglomerates under other contact parameters, keeping them.

    Step 3-4 of :func:`form_agglomerates` (damped settling, check, quench) started from
    given API positions instead of an insertion. Used to impact the *same*
    configurations with a softened stiffness (:func:`jaxdpi.dem.softening.soften`):
    the equilibrium overlap of a softened cohesive contact is several times the real
    one, and an agglomerate formed stiff and impacted soft would start with every
    contact pulling in (releasing energy comparable to the work of separation). The
    API move radially by the overlap change (nm); ``stats['max_shift']`` (m) reports
    the largest API displacement relative to the carrier.

    Args:
        spec: AgglomerateSpec. api_positions: (B, n_sim, 3) or (n_sim, 3) API centres
            relative to the carrier (m), e.g. ``Formed.api_positions``.
        params: DEMParams to settle under (gravity is removed).
        dt: time step (s), checked against ``params`` and the real stiffness.
        damping_rate, damping_time, ke_tolerance, max_settle_rounds, config: as in
            :func:`form_agglomerates`.

    Returns:
        :class:`Formed` (seeds -1; stats as :func:`form_agglomerates` plus 'max_shift').

    Raises:
        RuntimeError if an API detaches or the kinetic-energy criterion is not met.
    """
    pos = np.asarray(api_positions, float)
    pos = pos[None] if pos.ndim == 2 else pos
    params = formation_params(params)
    config = DEMConfig() if config is None else config
    plist = [agglomerate_particles(spec, p) for p in pos]
    sim = _formation_simulation(spec, config, float(dt))
    check_time_step(float(dt), plist[0], params, 0.1)
    b = pos.shape[0]
    pb = broadcast_params(params, b)
    st = _batch.init_batch(sim, plist, pb)
    p0 = plist[0]
    species = np.asarray(p0.species)
    api = species == mat.API
    w_sep = separation_work(params, spec)
    n_damp = max(1, int(round(damping_time / dt)))
    for _ in range(max(1, int(max_settle_rounds))):
        st = _batch.damped_run_batch(sim, st, pb, n_damp, damping_rate)
        max_ke = _max_api_kinetic_energy(st, p0, api)
        if np.all(max_ke <= ke_tolerance * w_sep):
            break
    x = np.asarray(st.particles.x)
    radius = np.asarray(p0.radius)
    stats = [contact_stats(x[k], radius, species) for k in range(b)]
    bad = [k for k in range(b) if stats[k]["attached"] < 1.0 or max_ke[k] > ke_tolerance * w_sep]
    if bad:
        k = bad[0]
        raise RuntimeError(
            f"re-settling (configuration {k}) failed: attached fraction "
            f"{stats[k]['attached']:.3f}, largest API kinetic energy {max_ke[k]:.3g} J "
            f"(tolerance {ke_tolerance * w_sep:.3g} J); raise damping_time"
        )
    new = x[:, 1:] - x[:, :1]
    out_stats = {key: np.array([s[key] for s in stats]) for key in stats[0]}
    out_stats["max_api_ke"] = max_ke
    out_stats["max_shift"] = np.linalg.norm(new - pos, axis=-1).max(axis=1)
    return Formed(new, np.full(b, -1), out_stats)


def _max_api_kinetic_energy(st, p0, api):
    """(B,) largest API kinetic energy (J) relative to the carrier, incl. rotation."""
    v = np.asarray(st.particles.v) - np.asarray(st.particles.v)[:, :1]
    w = np.asarray(st.particles.omega)
    m = np.asarray(p0.total_mass)
    inertia = np.asarray(p0.inertia * p0.weight)
    ke = 0.5 * m * np.sum(v**2, -1) + 0.5 * inertia * np.sum(w**2, -1)
    return ke[:, api].max(axis=1)
