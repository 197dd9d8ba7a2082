"""Impact set-up: the test types and run control (:class:`ImpactSpec`), the start
geometry of wall and agglomerate-agglomerate impacts, and the cached batched
``Simulation`` of one layout (see :mod:`jaxdpi.scenarios.impact` for the rules)."""

from __future__ import annotations

import dataclasses
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi import metrics
from jaxdpi.dem import DEMConfig, DEMParams, PlaneWall, Simulation
from jaxdpi.dem.forces import TANGENTIAL_CAPS
from jaxdpi.dem.particles import Particles
from jaxdpi.scenarios import _batch
from jaxdpi.scenarios.agglomerate import AgglomerateSpec, agglomerate_particles, formation_params

PAIR_SEED_OFFSET = 100_003  # seed of agglomerate B = seed of A + this
TARGETS = ("wall", "agglomerate")


@dataclasses.dataclass(frozen=True)
class ImpactSpec:
    """One impact test type and its run control (SI units).

    Attributes:
        target: 'wall' or 'agglomerate'.
        angle_deg: angle between the velocity and the wall / tangent plane: 90 normal,
            45 oblique; in (0, 90].
        approach_time: time (s) from the start to the nominal first contact.
        check_every: time (s) between stopping-rule checks.
        settle_checks: consecutive checks the settled criteria must hold.
        min_after_contact: shortest run after the nominal contact (s).
        max_time: longest run (s).
        dt: time step (s). skin: Verlet skin (m).
        wall_cohesion: particle-wall van der Waals (paper: off).
        link_gap: cluster contact criterion (m). cutoff: FPF cut-off diameter (m).
        escape_gap: a lone detached API farther than this (m) from every other particle
            and receding from all of them is frozen (see the escape rule in
            ``jaxdpi.scenarios._impact_observe``); 0 switches the rule off.
        settle_on_fpf: also require a steady FPF to stop (released API keep meeting and
            re-clustering for 100+ us after the DF is fixed, which lowers FPF slowly).
        rolling_model, scale_rolling: :class:`DEMConfig` rolling options (diagnostics).
        tangential_cap: :class:`DEMConfig` Coulomb limit of the tangential force:
            'liggghts' (the authors' spring-only cap at mu |F_n|, default) or 'total'
            (spring + dashpot capped at mu max(F_n, 0); docs/physics.md §2).
        api_api: API-API interactions on (False: a diagnostic that removes API-API
            collisions and cohesion).
        chunk_steps: steps per compiled call between host checks. Under ``vmap`` the
            engine's while-loop runs until *every* member needs a list rebuild, so
            members that need one early idle; chunks shorter than the fastest
            member's rebuild interval (~500 steps at 1 m/s with a 2 um skin) keep the
            batch in lock-step (measured: 0.47x -> see MICROSCALE_NOTES.md).
    """

    target: str = "wall"
    angle_deg: float = 90.0
    approach_time: float = 2e-6
    check_every: float = 10e-6
    settle_checks: int = 5
    min_after_contact: float = 100e-6
    max_time: float = 300e-6
    dt: float = 2e-9
    skin: float = 2e-6
    wall_cohesion: bool = False
    link_gap: float = metrics.LINK_GAP
    cutoff: float = metrics.DEFAULT_CUTOFF
    escape_gap: float = 5e-6
    settle_on_fpf: bool = False
    rolling_model: str = "cdt"
    scale_rolling: bool = True
    tangential_cap: str = "liggghts"
    api_api: bool = True
    chunk_steps: int = 200

    def __post_init__(self):
        if self.target not in TARGETS:
            raise ValueError(f"target must be one of {TARGETS}, got {self.target!r}")
        if not 0 < self.angle_deg <= 90:
            raise ValueError(f"angle_deg must be in (0, 90] degrees, got {self.angle_deg}")
        for name in ("approach_time", "check_every", "max_time", "dt", "skin"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not self.min_after_contact >= 0:
            raise ValueError(f"min_after_contact must be >= 0 s, got {self.min_after_contact}")
        if int(self.settle_checks) < 1:
            raise ValueError(f"settle_checks must be >= 1, got {self.settle_checks}")
        metrics.check_cutoff(self.cutoff)
        if self.tangential_cap not in TANGENTIAL_CAPS:
            raise ValueError(
                f"tangential_cap must be one of {TANGENTIAL_CAPS}, got {self.tangential_cap!r}"
            )

    @property
    def name(self) -> str:
        return f"{self.target}_{int(round(self.angle_deg))}"

    def tangential(self, v_n):
        """Tangential speed (m/s) that goes with normal speed v_n at this angle."""
        return 0.0 if self.angle_deg == 90 else v_n / np.tan(np.deg2rad(self.angle_deg))


def check_speeds(speeds) -> np.ndarray:
    """Validate normal impact speeds (m/s): finite and > 0."""
    s = np.atleast_1d(np.asarray(speeds, dtype=float))
    if s.size == 0 or not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ValueError(
            f"speed (normal impact speed, m/s) must be finite and > 0, got {s.tolist()}"
        )
    return s


# --------------------------------------------------------------------- geometry
def _surface_extent(spec: AgglomerateSpec, api_positions, axis, sign):
    """Largest sign * (x_axis +- r) over the agglomerate's surface (carrier at 0)."""
    ext = np.r_[spec.carrier_radius, sign * api_positions[:, axis] + spec.sim_api_radius]
    return float(ext.max())


def wall_impact_particles(spec: AgglomerateSpec, imp: ImpactSpec, api_positions, v_n) -> Particles:
    """One agglomerate above the wall z = 0, its lowest surface v_n * approach_time away."""
    low = _surface_extent(spec, api_positions, 2, -1.0)
    gap = v_n * imp.approach_time
    centre = (0.0, 0.0, low + gap)
    return agglomerate_particles(spec, api_positions, centre, (imp.tangential(v_n), 0.0, -v_n))


def pair_impact_particles(spec: AgglomerateSpec, imp: ImpactSpec, api_a, api_b, v_n) -> Particles:
    """Agglomerates A (at 0) and B (along +x) approaching each other (see module doc)."""
    v_t = imp.tangential(v_n)
    gap = 2.0 * v_n * imp.approach_time
    sep = _surface_extent(spec, api_a, 0, 1.0) + _surface_extent(spec, api_b, 0, -1.0) + gap
    pa = agglomerate_particles(spec, api_a, (0.0, 0.0, 0.0), (v_n, v_t, 0.0))
    pb = agglomerate_particles(
        spec, api_b, (sep, 2.0 * v_t * imp.approach_time, 0.0), (-v_n, -v_t, 0.0)
    )
    return _concat(pa, pb)


def _concat(pa: Particles, pb: Particles) -> Particles:
    out = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), pa, pb)
    return eqx.tree_at(lambda p: p.pid, out, jnp.arange(out.x.shape[0], dtype=jnp.int32))


# --------------------------------------------------------------------- simulation
@functools.lru_cache(maxsize=32)
def _impact_simulation(
    spec: AgglomerateSpec,
    target: str,
    skin: float,
    dt: float,
    wall_cohesion: bool,
    max_speed: float,
    rolling_model: str = "cdt",
    scale_rolling: bool = True,
    api_api: bool = True,
    stiffness: tuple | None = None,
    tangential_cap: str = "liggghts",
) -> Simulation:
    # Cached per layout so repeated calls (seeds, speeds, resumed sweeps) reuse the
    # compiled programs. ``stiffness`` (see _stiffness_key) gives the moduli the time
    # step is checked against; None = the paper's (a softened run needs its own, or its
    # larger time step would be refused against the real stiffness).
    from jaxdpi.scenarios.agglomerate import insert_api

    rng = np.random.default_rng(0)
    api = insert_api(rng, spec.n_sim, spec.carrier_radius, spec.sim_api_radius, (2e-9, 20e-9))
    imp = ImpactSpec(target=target, skin=skin, dt=dt)
    p = (
        wall_impact_particles(spec, imp, api, 1.0)
        if target == "wall"
        else pair_impact_particles(spec, imp, api, api, 1.0)
    )
    walls = (
        (PlaneWall((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), cohesive=wall_cohesion),)
        if target == "wall"
        else ()
    )
    check_params = formation_params()
    if stiffness is not None:
        young, young_wall, poisson, poisson_wall = stiffness
        check_params = eqx.tree_at(
            lambda q: (q.young, q.young_wall, q.poisson, q.poisson_wall),
            check_params,
            tuple(jnp.asarray(v, jnp.float64) for v in (young, young_wall, poisson, poisson_wall)),
        )
    return _batch.BatchSimulation(
        p,
        check_params,
        walls=walls,
        config=DEMConfig(
            skin=skin,
            rolling_model=rolling_model,
            scale_rolling=scale_rolling,
            tangential_cap=tangential_cap,
            interactions=((0, 0), (0, 1), (1, 1)) if api_api else ((0, 0), (0, 1)),
        ),
        dt=dt,
        max_speed=max_speed,
    )


def impact_simulation(
    spec: AgglomerateSpec, imp: ImpactSpec, max_speed: float = 1.0, stiffness: tuple | None = None
) -> Simulation:
    """The (cached) batch Simulation for ``imp``'s target, skin, dt, wall cohesion and
    contact model, time step checked up to ``max_speed`` (m/s); ``stiffness`` as in
    :func:`_impact_simulation` (None: the paper's moduli)."""
    return _impact_simulation(
        spec,
        imp.target,
        float(imp.skin),
        float(imp.dt),
        bool(imp.wall_cohesion),
        float(max_speed),
        imp.rolling_model,
        bool(imp.scale_rolling),
        bool(imp.api_api),
        stiffness,
        imp.tangential_cap,
    )


def _stiffness_key(params: DEMParams) -> tuple:
    """Hashable (young, young_wall, poisson, poisson_wall) of concrete params."""
    return (
        tuple(float(v) for v in np.asarray(params.young)),
        float(params.young_wall),
        tuple(float(v) for v in np.asarray(params.poisson)),
        float(params.poisson_wall),
    )


def carrier_indices(spec: AgglomerateSpec, imp: ImpactSpec):
    """Indices of the carriers in an impact system."""
    return (0,) if imp.target == "wall" else (0, spec.n_sim + 1)
