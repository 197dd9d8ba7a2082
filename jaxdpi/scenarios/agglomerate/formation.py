"""Carrier-API agglomerates (Liu et al. 2021, section 2.4).

Protocol (paper): API are inserted uniformly at random, non-overlapping, in a thin shell
around the carrier; cohesion is switched on and the API are pulled onto the carrier.

jaxdpi's protocol (:func:`form_agglomerates`):

1. *Insertion* -- random sequential addition: each API centre gets a uniformly random
   direction and a surface gap drawn uniformly from ``insert_gap`` (m); a candidate
   overlapping an API already placed is redrawn. Seeded (numpy ``default_rng(seed)``).
2. *Landing* -- undamped DEM with cohesion until every API is *attached*: in the
   carrier's cluster (touching the carrier, or an attached API; :mod:`jaxdpi.metrics`).
3. *Settling* -- ``damping_time`` of DEM with a velocity damping
   ``v, omega *= exp(-damping_rate dt)`` per step, which kills the contact
   oscillations the landing leaves.
4. *Check and quench* -- all API still attached and the largest API kinetic energy
   below ``ke_tolerance`` x the work of separation of one API-carrier contact
   (A R*/(6 s_min)); then every velocity is set to zero. A failure raises.

The paper-literal variant is ``insert_gap=(s_min, 0.5e-6)``, no damping: landing from
0.5 um takes 0.6-0.7 ms (3e5 steps at 2 ns). The default inserts within 2-20 nm of the
carrier and damps, which lands in about 2 us. Both give API at the random insertion
directions (the pull is radial and the API barely move sideways), so the resulting
agglomerates are statistically the same; experiments/fig4_microscale.py --formation-check
measures it (attached fraction, contact counts, overlaps, impact DF).

Representative agglomerates (coarsening factor N): the same carrier with n_api / N API
of weight N, inserted the same way. Discrete Parcel Method agglomerates: n_api / N
parcels of radius N^(1/3) r_api and weight 1, each holding N primaries.

Agglomerates can also be made from given API positions (array or file), skipping
formation: :func:`agglomerate_from_positions`, :func:`read_positions`.

Geometry convention: the carrier is particle 0 at the origin; API follow.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi import materials as mat
from jaxdpi import metrics
from jaxdpi.coarse import check_coarsening_factor
from jaxdpi.dem import (
    DEMConfig,
    DEMParams,
    Simulation,
    broadcast_params,
    check_time_step,
    make_particles,
)
from jaxdpi.scenarios import _batch

# Densest packing of equal circles in a plane (hexagonal), an upper bound for a monolayer.
_HEX_DENSITY = math.pi / (2.0 * math.sqrt(3.0))


@dataclasses.dataclass(frozen=True)
class AgglomerateSpec:
    """What an agglomerate is made of (SI units).

    Attributes:
        carrier_diameter, api_diameter: primary diameters (m).
        n_api: API primaries per carrier (paper: 130 for 5 um API).
        density_carrier, density_api: kg/m^3.
        factor: coarsening factor N (>= 1, divides n_api).
        method: 'representative' (n_api/N API of weight N) or 'parcel' (DPM: n_api/N
            parcels of diameter N^(1/3) d_api).
    """

    carrier_diameter: float = mat.PAPER_CARRIER_DIAMETER
    api_diameter: float = mat.PAPER_API_DIAMETER
    n_api: int = 130
    density_carrier: float = mat.PAPER_DENSITY
    density_api: float = mat.PAPER_DENSITY
    factor: int = 1
    method: str = "representative"

    def __post_init__(self):
        for name in ("carrier_diameter", "api_diameter", "density_carrier", "density_api"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value}")
        if int(self.n_api) != self.n_api or self.n_api < 1:
            raise ValueError(f"n_api must be an integer >= 1, got {self.n_api}")
        if self.method not in ("representative", "parcel"):
            raise ValueError(f"method must be 'representative' or 'parcel', got {self.method!r}")
        check_coarsening_factor(int(self.n_api), self.factor)

    @property
    def n_sim(self) -> int:
        """Simulated API (or parcels) per carrier."""
        return int(self.n_api) // int(self.factor)

    @property
    def carrier_radius(self) -> float:
        return 0.5 * self.carrier_diameter

    @property
    def sim_api_radius(self) -> float:
        """Radius (m) of a simulated API sphere (a parcel is N^(1/3) larger)."""
        r = 0.5 * self.api_diameter
        return r * self.factor ** (1.0 / 3.0) if self.method == "parcel" else r

    @property
    def weight(self) -> float:
        """DEM weight of a simulated API (N for representative, 1 for a parcel)."""
        return float(self.factor) if self.method == "representative" else 1.0

    def primaries(self):
        """(1 + n_sim,) primaries per particle: carrier 1, each API/parcel N."""
        return np.r_[1.0, np.full(self.n_sim, float(self.factor))]


def api_count(
    mass_fraction,
    carrier_diameter=70e-6,
    api_diameter=5e-6,
    density_carrier=1520.0,
    density_api=1520.0,
) -> int:
    """API primaries per carrier for an API mass fraction m_API / (m_API + m_carrier).

    0.045 gives 129 for 5 um API on a 70 um carrier (paper: "around 130") and 2020 for
    2 um API ("around 2000").
    """
    if not 0 < mass_fraction < 1:
        raise ValueError(f"mass_fraction must be in (0, 1), got {mass_fraction}")
    ratio = density_carrier * carrier_diameter**3 / (density_api * api_diameter**3)
    return max(1, round(mass_fraction / (1.0 - mass_fraction) * ratio))


def monolayer_capacity(carrier_radius, api_radius) -> int:
    """Upper bound on API of radius r in one layer on a carrier of radius R.

    Hexagonal packing of the API cross-sections on the sphere through their centres,
    (pi/(2 sqrt 3)) 4 (R + r)^2 / r^2; random insertion jams at roughly 60 % of this.
    """
    return int(_HEX_DENSITY * 4.0 * (carrier_radius + api_radius) ** 2 / api_radius**2)


def check_monolayer(spec: AgglomerateSpec) -> None:
    """Raise ValueError if the simulated API cannot fit in a monolayer on the carrier."""
    cap = monolayer_capacity(spec.carrier_radius, spec.sim_api_radius)
    if spec.n_sim > cap:
        raise ValueError(
            f"n_api: {spec.n_sim} API of diameter {2 * spec.sim_api_radius * 1e6:.3g} um cannot form a "
            f"monolayer on a {spec.carrier_diameter * 1e6:.3g} um carrier (at most {cap} fit even "
            "in hexagonal packing); lower the API count or mass fraction"
        )


def insert_api(rng, n, carrier_radius, api_radius, gap_range, max_tries=200_000):
    """Random sequential addition of n non-overlapping API in a shell (carrier at 0).

    Args:
        rng: numpy Generator. n: API count. carrier_radius, api_radius: m.
        gap_range: (lo, hi) surface gap from the carrier (m), 0 <= lo <= hi.
        max_tries: candidates drawn before giving up.

    Returns:
        (n, 3) API centres (m).

    Raises:
        ValueError if the shell jams before n API are placed.
    """
    lo, hi = (float(g) for g in gap_range)
    if not 0 <= lo <= hi:
        raise ValueError(f"insert_gap must satisfy 0 <= lo <= hi (m), got {gap_range}")
    placed = np.empty((n, 3))
    count, tries = 0, 0
    min_d2 = (2.0 * api_radius) ** 2
    while count < n:
        if tries >= max_tries:
            raise ValueError(
                f"n_api: only {count} of {n} API fit by random insertion on the carrier "
                f"(random packing jams near 55 % coverage; capacity bound "
                f"{monolayer_capacity(carrier_radius, api_radius)})"
            )
        k = min(256, n - count)
        d = rng.normal(size=(k, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        cand = d * (carrier_radius + api_radius + rng.uniform(lo, hi, size=(k, 1)))
        tries += k
        for c in cand:  # sequential: each accepted API blocks later candidates
            if count and np.min(np.sum((placed[:count] - c) ** 2, axis=1)) < min_d2:
                continue
            placed[count] = c
            count += 1
            if count == n:
                break
    return placed


def agglomerate_particles(
    spec: AgglomerateSpec, api_positions, centre=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0)
):
    """Particles of one agglomerate: carrier (index 0) at ``centre``, then the API.

    Args:
        spec: AgglomerateSpec. api_positions: (n_sim, 3) API centres relative to the
            carrier centre (m). centre: (3,) m. velocity: (3,) m/s, given to all.
    """
    api_positions = np.asarray(api_positions, float)
    if api_positions.shape != (spec.n_sim, 3):
        raise ValueError(
            f"api_positions must have shape ({spec.n_sim}, 3), got {api_positions.shape}"
        )
    x = np.vstack([np.zeros((1, 3)), api_positions]) + np.asarray(centre, float)
    n = spec.n_sim + 1
    return make_particles(
        x,
        np.r_[spec.carrier_radius, np.full(spec.n_sim, spec.sim_api_radius)],
        density=np.r_[spec.density_carrier, np.full(spec.n_sim, spec.density_api)],
        species=np.r_[mat.CARRIER, np.full(spec.n_sim, mat.API)],
        weight=np.r_[1.0, np.full(spec.n_sim, spec.weight)],
        v=np.tile(np.asarray(velocity, float), (n, 1)),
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


# ---------------------------------------------------------------------- given positions
def agglomerate_from_positions(
    spec: AgglomerateSpec, api_positions, carrier_centre=(0.0, 0.0, 0.0)
) -> Formed:
    """Agglomerates from given API positions, skipping formation.

    Args:
        spec: AgglomerateSpec (``n_sim`` must match the count given).
        api_positions: (n_sim, 3) or (B, n_sim, 3) API centres (m), absolute, with the
            carrier at ``carrier_centre`` (m).

    Returns:
        :class:`Formed` with positions relative to the carrier (seeds -1).
    """
    pos = np.asarray(api_positions, float)
    if pos.ndim == 2:
        pos = pos[None]
    if pos.ndim != 3 or pos.shape[1:] != (spec.n_sim, 3):
        raise ValueError(
            f"api_positions must have shape (B, {spec.n_sim}, 3) or ({spec.n_sim}, 3), got {np.shape(api_positions)}"
        )
    if not np.all(np.isfinite(pos)):
        raise ValueError("api_positions must be finite")
    pos = pos - np.asarray(carrier_centre, float)
    p0 = agglomerate_particles(spec, pos[0])
    radius, species = np.asarray(p0.radius), np.asarray(p0.species)
    stats = [contact_stats(np.vstack([np.zeros((1, 3)), q]), radius, species) for q in pos]
    out = {key: np.array([s[key] for s in stats]) for key in stats[0]}
    return Formed(pos, np.full(pos.shape[0], -1), out)


def read_positions(path, units="m"):
    """Read particle positions from an XYZ file or a plain-text table.

    Formats:
        ``.xyz``: first line the count, second a comment, then ``name x y z`` lines; a
        name starting with 'C' (or 'carrier') is the carrier, anything else an API.
        other (plain text, '#' comments): rows ``x y z`` (all API) or ``x y z species``
        (0 carrier, 1 API).

    Args:
        path: file path. units: 'm' or 'um' (micrometres).

    Returns:
        (carrier_centres (Nc, 3), api_positions (Na, 3)) in metres.
    """
    path = Path(path)
    scale = {"m": 1.0, "um": 1e-6}.get(units)
    if scale is None:
        raise ValueError(f"units must be 'm' or 'um', got {units!r}")
    lines = path.read_text().splitlines()
    if path.suffix.lower() == ".xyz":
        count = int(lines[0].split()[0])
        rows = [ln.split() for ln in lines[2 : 2 + count]]
        if len(rows) != count:
            raise ValueError(f"{path}: header says {count} atoms, found {len(rows)} lines")
        names = [r[0] for r in rows]
        xyz = np.array([[float(v) for v in r[1:4]] for r in rows])
        is_carrier = np.array([n.lower().startswith("c") for n in names])
    else:
        data = np.loadtxt(path, comments="#", ndmin=2)
        if data.shape[1] not in (3, 4):
            raise ValueError(
                f"{path}: expected 3 or 4 columns (x y z [species]), got {data.shape[1]}"
            )
        xyz = data[:, :3]
        is_carrier = data[:, 3] == mat.CARRIER if data.shape[1] == 4 else np.zeros(len(data), bool)
    xyz = xyz * scale
    return xyz[is_carrier], xyz[~is_carrier]


def write_xyz(path, x, species, comment="jaxdpi agglomerate (m)"):
    """Write positions (N,3) (m) and species (N,) as an XYZ file (C = carrier, A = API)."""
    x = np.asarray(x, float)
    species = np.asarray(species)
    lines = [str(len(x)), comment]
    lines += [
        f"{'C' if s == mat.CARRIER else 'A'} {p[0]:.12e} {p[1]:.12e} {p[2]:.12e}"
        for s, p in zip(species, x, strict=True)
    ]
    Path(path).write_text("\n".join(lines) + "\n")
