"""Microscale impact tests (Liu et al. 2021, section 3.1, Fig. 4 a-d).

Four test types (``ImpactSpec.target`` x ``angle_deg``):

* agglomerate-wall, 90 deg and 45 deg: one agglomerate flies at the plane z = 0 (normal
  +z, particle-wall cohesion off by default) with velocity (v_n / tan(angle), 0, -v_n);
* agglomerate-agglomerate, 90 deg and 45 deg: agglomerate A (seed s) and B (seed
  s + PAIR_SEED_OFFSET) fly at each other along x, A with (v_n, v_t, 0) and B with
  (-v_n, -v_t, 0), v_t = v_n / tan(angle), so each body's normal speed is v_n (the
  relative normal speed is 2 v_n, which for two equal bodies is the symmetric
  counterpart of a wall impact at v_n). B starts offset in y by 2 v_t t_a so that the
  centres line up along x when the bodies meet.

The *impact speed* is always the normal component v_n (m/s), in (0, 1] for Fig. 4.

Start distance. The paper starts 0.02 cm centre-wall (0.04 cm centre-centre). Without
gravity or gas, the flight before contact is a rigid translation of a quenched
agglomerate, so jaxdpi starts the bodies closer with the same velocity: the nearest
surfaces are ``v_rel,n * approach_time`` apart (default approach_time = 2 us), which
also makes every member of a batch touch at the same time.

Stopping rule (documented, per batch member). Every ``check_every`` seconds the
clusters are recomputed. A member is *settled* when, at ``settle_checks`` consecutive
checks, (a) at least ``min_after_contact`` has passed since the nominal contact, (b)
the bodies are apart or bound -- wall: the carrier does not touch the wall and moves
away from it; pair: the two carriers are in different clusters and recede, or are in
one cluster -- and (c) DF is the same as at the previous
check (and FPF too with ``settle_on_fpf=True``: released API keep meeting and
re-clustering long after the DF is fixed, which lowers FPF slowly; measured: at
1 m/s DF is fixed about 40 us after contact, FPF drifts by ~0.02-0.03 over the next
100-200 us). The batch stops when every member is settled, or at ``max_time``
(members then report ``settled = False``).

The defaults (DF unchanged over ``settle_checks`` = 5 checks, i.e. 50 us, and at least
``min_after_contact`` = 100 us after contact) come from a measurement: with the former
2 checks / 20 us, coarse agglomerates (N >= 10, wall 90 deg, 1 m/s) stopped at 40 us
while API were still being knocked off by API-API collisions (N = 10, seeds 0-2: DF
0.308 at 40 us, 0.436 at 110 us and the same at 270 us); N = 1 batches ran ~130 us
and moved by <= 0.005 when run longer (experiments/MICROSCALE_NOTES.md).

Escape rule (cost only). A lone detached API farther than ``escape_gap`` from every
other interacting particle, receding from all of them (and, in wall tests, moving away
from the wall) is set inactive: it keeps flying ballistically, still counts in DF/FPF
as a released singlet, but no longer interacts or triggers neighbour-list rebuilds.
Beyond the van der Waals cutoff (R* < 2.5 um here) no force acts on it, so this only
drops the cost of the fast-flying fragments. ``escape_gap=0`` switches it off.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import time
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi import metrics
from jaxdpi.dem import (
    DEMConfig,
    DEMParams,
    PlaneWall,
    Simulation,
    broadcast_params,
    check_time_step,
)
from jaxdpi.dem.particles import Particles
from jaxdpi.io.checkpoint import SettingsDiffer
from jaxdpi.runner.dem import list_sizes, with_list_sizes
from jaxdpi.runner.loop import drive
from jaxdpi.runner.progress import Progress
from jaxdpi.runner.resume import Checkpoint
from jaxdpi.scenarios import _batch
from jaxdpi.scenarios._impact_observe import _observe_fn, carrier_indices  # noqa: F401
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
            interactions=((0, 0), (0, 1), (1, 1)) if api_api else ((0, 0), (0, 1)),
        ),
        dt=dt,
        max_speed=max_speed,
    )


def _stiffness_key(params: DEMParams) -> tuple:
    """Hashable (young, young_wall, poisson, poisson_wall) of concrete params."""
    return (
        tuple(float(v) for v in np.asarray(params.young)),
        float(params.young_wall),
        tuple(float(v) for v in np.asarray(params.poisson)),
        float(params.poisson_wall),
    )


class ImpactResult(NamedTuple):
    """Per-run results of a batch, each with leading axis B = len(seeds) * len(speeds)
    (seed-major). df, fpf: (B,). size_fraction: (B, max_size). n_clusters: (B,) int.
    settled: (B,) bool. t_settled: (B,) s, time of the check from which the member was
    settled (nan if never). t_end: (B,) s. steps: (B,) int. seed, speed: (B,).
    final_x, final_v: (B, N, 3) final positions (m) and velocities (m/s) if kept."""

    df: np.ndarray
    fpf: np.ndarray
    size_fraction: np.ndarray
    n_clusters: np.ndarray
    settled: np.ndarray
    t_settled: np.ndarray
    t_end: np.ndarray
    steps: np.ndarray
    seed: np.ndarray
    speed: np.ndarray
    final_x: np.ndarray | None = None
    final_v: np.ndarray | None = None


def run_impacts(
    spec: AgglomerateSpec,
    imp: ImpactSpec,
    api_a,
    speeds,
    params: DEMParams | None = None,
    api_b=None,
    progress=False,
    keep_positions=False,
    label=None,
    checkpoint=None,
) -> ImpactResult:
    """Run every (configuration, speed) combination of one test type in one batch.

    Args:
        spec: AgglomerateSpec. imp: ImpactSpec.
        api_a: (S, n_sim, 3) API positions relative to the carrier (m), one per seed
            (e.g. ``Formed.api_positions``).
        speeds: (V,) normal impact speeds (m/s), > 0.
        params: DEMParams (gravity removed); default the paper's Table 2.
        api_b: (S, n_sim, 3) positions of agglomerate B (pair tests only).
        progress: show a progress bar over the simulated time.
        keep_positions: also return the final positions (B, N, 3).
        checkpoint: optional checkpoint header path (``.json``), see
            :func:`run_impact_members`.

    Returns:
        :class:`ImpactResult` with B = S * V members, seed-major.

    Raises:
        jaxdpi.runner.Interrupted: Ctrl-C (the last checkpoint, if any, is intact).
    """
    speeds = check_speeds(speeds)
    api_a = np.asarray(api_a, float)
    if api_a.ndim == 2:
        api_a = api_a[None]
    if imp.target == "agglomerate":
        if api_b is None:
            raise ValueError(
                "api_b (positions of the second agglomerate) is required for target='agglomerate'"
            )
        api_b = np.asarray(api_b, float)
        api_b = api_b[None] if api_b.ndim == 2 else api_b
        if api_b.shape != api_a.shape:
            raise ValueError(f"api_b must have the shape of api_a {api_a.shape}, got {api_b.shape}")
    params = formation_params(params)
    members, seed_idx, speed_val = [], [], []
    for k in range(api_a.shape[0]):
        for v in speeds:
            if imp.target == "wall":
                members.append(wall_impact_particles(spec, imp, api_a[k], v))
            else:
                members.append(pair_impact_particles(spec, imp, api_a[k], api_b[k], v))
            seed_idx.append(k)
            speed_val.append(v)
    r = run_impact_members(
        spec,
        imp,
        members,
        speed_val,
        broadcast_params(params, len(members)),
        progress=progress,
        keep_positions=keep_positions,
        label=label,
        checkpoint=checkpoint,
    )
    return r._replace(seed=np.asarray(seed_idx))


def run_impact_members(
    spec: AgglomerateSpec,
    imp: ImpactSpec,
    members,
    speeds,
    params_batch: DEMParams,
    progress=False,
    keep_positions=False,
    label=None,
    mesh=None,
    checkpoint=None,
) -> ImpactResult:
    """Run a batch of impact systems of one layout in one compiled batched call.

    The batch may mix anything that keeps the array shapes: API configurations, impact
    speeds, per-member parameters (Hamaker constant, s_min, ...) and particle masses
    (densities). :func:`run_impacts` builds such a batch over seeds x speeds; the
    parameter sweeps (:mod:`jaxdpi.sweep`) build it over their points.

    Args:
        spec: AgglomerateSpec giving the layout (sizes, counts, weights); the members'
            own masses are used. imp: ImpactSpec.
        members: list of B :class:`Particles` (from :func:`wall_impact_particles` or
            :func:`pair_impact_particles`).
        speeds: (B,) their normal impact speeds (m/s).
        params_batch: DEMParams with a leading axis B (gravity is removed here).
        mesh: optional ``jax.sharding.Mesh`` with one axis ``"batch"``: the batch axis
            is sharded over its devices (see :mod:`jaxdpi.runner.shard`; B is padded to
            a multiple of the device count and the padding dropped from the result).
        checkpoint: optional checkpoint header path (``.json``; the leaves go beside
            it). The batch then runs on :func:`jaxdpi.runner.drive`, one chunk per
            stopping-rule check (``check_every``), and the whole state (DEM batch and
            stopping-rule bookkeeping) is saved after every check. If the file exists,
            the run resumes from it: the result is the same, bit for bit, as an
            uninterrupted run. It must belong to this batch (layout, ImpactSpec, speeds
            and every member's start and parameters, by digest), or a ValueError says
            so. The caller removes it once the result is stored
            (:meth:`jaxdpi.runner.Checkpoint.remove`).

    Returns:
        :class:`ImpactResult` with B members (``seed`` = member index).

    Raises:
        jaxdpi.runner.Interrupted: Ctrl-C (the last checkpoint, if any, is intact).
    """
    from jaxdpi.runner import shard

    speeds = check_speeds(speeds)
    b = len(members)
    if speeds.shape != (b,):
        raise ValueError(f"speeds must have one entry per member ({b}), got {speeds.shape}")
    params_batch = eqx.tree_at(
        lambda p: p.gravity, params_batch, jnp.zeros_like(jnp.asarray(params_batch.gravity))
    )
    v_rel = (
        float(np.max(speeds))
        * (2.0 if imp.target == "agglomerate" else 1.0)
        / np.sin(np.deg2rad(imp.angle_deg))
    )
    max_speed = float(np.ceil(v_rel * 10) / 10)
    sim = _impact_simulation(
        spec,
        imp.target,
        float(imp.skin),
        float(imp.dt),
        bool(imp.wall_cohesion),
        max_speed,
        imp.rolling_model,
        bool(imp.scale_rolling),
        bool(imp.api_api),
        _stiffness_key(_batch.unstack(params_batch, 0)),
    )
    for k in _distinct_members(members, params_batch):
        check_time_step(imp.dt, members[k], _batch.unstack(params_batch, k), max_speed)
    n_pad = shard.padding(b, mesh)
    padded = list(members) + [members[0]] * n_pad
    pb = shard.pad_tree(params_batch, n_pad)
    observe = _observe_fn(spec, imp)
    check_steps = max(1, int(round(imp.check_every / imp.dt)))
    max_steps = int(np.ceil(imp.max_time / imp.dt))
    run = _initial_run(_batch.init_batch(sim, padded, pb), observe, b)
    ck = None
    if checkpoint is not None:
        ck = _impact_checkpoint(checkpoint, spec, imp, speeds, members, params_batch, n_pad)
        run, saved = _resume(ck, run)
        # wall seconds of the impacts over every session, for the caller's records
        earlier, t_session = float(saved.get("wall_s", 0.0)), time.perf_counter()
        ck.extra = lambda: {"wall_s": earlier + time.perf_counter() - t_session}
    st, pb = shard.put_batch((run.dem, pb), mesh)
    run = eqx.tree_at(lambda r: r.dem, run, st)
    advance = _check_interval_fn(sim, imp, observe, pb, b, check_steps)

    def settled(r: _ImpactRun) -> bool:
        done = (
            np.all(r.streak >= imp.settle_checks) or int(np.asarray(r.dem.step).max()) >= max_steps
        )
        return int(r.checks) > 0 and bool(done)

    bar = Progress(
        max_steps * imp.dt * 1e6,
        label or imp.name,
        enabled=progress,
        unit="us",
        initial=int(run.t.max() * 1e6) if int(run.checks) else 0,
    )
    run = drive(
        advance,
        run,
        n_chunks=-(-max_steps // check_steps),
        start_chunk=int(run.checks),
        checkpoint=ck,
        progress=bar,
        measure=lambda _k, r: int(r.t.max() * 1e6),
        label=label or imp.name,
        until=settled,
    )
    st = run.dem
    done = run.streak >= imp.settle_checks
    return ImpactResult(
        df=run.df,
        fpf=run.fpf,
        size_fraction=run.sizes,
        n_clusters=run.n_clusters,
        settled=done,
        t_settled=np.where(done, run.t_settled, np.nan),
        t_end=run.t,
        steps=np.asarray(st.step)[:b],
        seed=np.arange(b),
        speed=speeds,
        final_x=np.asarray(st.particles.x)[:b] if keep_positions else None,
        final_v=np.asarray(st.particles.v)[:b] if keep_positions else None,
    )


class _ImpactRun(eqx.Module):
    """The impact loop's state after ``checks`` stopping-rule checks, as checkpointed.

    ``dem``: the (padded) batched DEM state. The rest is the host bookkeeping of the
    stopping rule, (B,) over the real members: the latest observation (df, fpf, sizes,
    n_clusters, t: the member times), the settled ``streak`` and ``t_settled``.
    """

    dem: object
    df: np.ndarray
    fpf: np.ndarray
    sizes: np.ndarray
    n_clusters: np.ndarray
    t: np.ndarray
    streak: np.ndarray
    t_settled: np.ndarray
    checks: np.ndarray


def _initial_run(st, observe, b: int) -> _ImpactRun:
    """The state before the first check (observation shapes from ``observe``'s types)."""
    shapes = jax.eval_shape(observe, st)
    df, fpf, sizes, ncl = (np.zeros((b,) + a.shape[1:], a.dtype) for a in shapes[:4])
    return _ImpactRun(
        dem=st,
        df=df,
        fpf=fpf,
        sizes=sizes,
        n_clusters=ncl,
        t=np.zeros(b, np.asarray(st.time).dtype),
        streak=np.zeros(b, np.int64),
        t_settled=np.full(b, np.nan),
        checks=np.asarray(0, np.int64),
    )


def _check_interval_fn(sim, imp: ImpactSpec, observe, pb, b: int, check_steps: int):
    """``advance(run) -> run``: ``check_steps`` steps, then one stopping-rule check
    (the chunk that :func:`jaxdpi.runner.drive` drives)."""
    t_contact = imp.approach_time

    def advance(run: _ImpactRun) -> _ImpactRun:
        st = sim.run_batch(run.dem, check_steps, pb, chunk_steps=imp.chunk_steps)
        df, fpf, sizes, ncl, apart, escaped = (np.asarray(a) for a in observe(st))
        if imp.escape_gap > 0 and np.any(escaped):
            st = eqx.tree_at(
                lambda s: s.particles.active, st, st.particles.active & ~jnp.asarray(escaped)
            )
        # the padding members (copies of member 0) are dropped from the bookkeeping
        df, fpf, sizes, ncl, apart = (a[:b] for a in (df, fpf, sizes, ncl, apart))
        t = np.asarray(st.time)[:b]
        first = int(run.checks) == 0
        same = np.zeros(b, bool) if first else (df == run.df)
        if imp.settle_on_fpf and not first:
            same = same & (fpf == run.fpf)
        ok = same & apart & (t >= t_contact + imp.min_after_contact)
        streak = np.where(ok, run.streak + 1, 0)
        newly = (streak == imp.settle_checks) & np.isnan(run.t_settled)
        t_settled = np.where(newly, t - imp.settle_checks * imp.check_every, run.t_settled)
        t_settled = np.where(streak == 0, np.nan, t_settled)
        return _ImpactRun(
            st, df, fpf, sizes, ncl, t, streak, t_settled, np.asarray(run.checks + 1, np.int64)
        )

    return advance


def _impact_checkpoint(path, spec, imp, speeds, members, params_batch, n_pad) -> Checkpoint:
    """The checkpoint of one impact batch: a resume must repeat the layout, the run
    control, the speeds and (by digest) every member's start and parameters."""
    digest = hashlib.sha256()
    for leaf in jax.tree_util.tree_leaves((list(members), params_batch)):
        a = np.asarray(leaf)
        digest.update(f"{a.dtype}{a.shape}".encode())
        digest.update(np.ascontiguousarray(a).tobytes())
    settings = {
        "agglomerate": dataclasses.asdict(spec),
        "impact": dataclasses.asdict(imp),
        "speeds": [float(v) for v in speeds],
        "members": len(members),
        "padding": int(n_pad),
        "start_digest": digest.hexdigest(),
    }
    return Checkpoint(path, kind="impact", settings=settings, skeleton=lambda r: list_sizes(r.dem))


def _resume(ck: Checkpoint, fresh: _ImpactRun) -> tuple[_ImpactRun, dict]:
    """``(fresh, {})`` or, if ``ck`` exists, the run it holds and its saved progress (a
    ValueError if it belongs to another batch)."""
    if not ck.exists():
        return fresh, {}
    try:
        ck.header()
    except SettingsDiffer as exc:
        raise ValueError(
            f"checkpoint {ck.path} belongs to another impact batch "
            f"({', '.join(sorted(exc.differ))} differ): remove it to start this one afresh"
        ) from None

    def like(header):
        dem = with_list_sizes(fresh.dem, header["skeleton"], batched=True)
        return eqx.tree_at(lambda r: r.dem, fresh, dem)

    run, _, _, progress = ck.load(like)
    return run, progress


def _distinct_members(members, params_batch) -> list[int]:
    """Indices of the members with distinct (masses, stiffness, restitution) for the
    time-step check (a batch usually repeats a few of them many times)."""
    seen, out = set(), []
    for k, m in enumerate(members):
        p = _batch.unstack(params_batch, k)
        key = (
            np.asarray(m.mass).tobytes(),
            np.asarray(p.young).tobytes(),
            np.asarray(p.restitution).tobytes(),
        )
        if key not in seen:
            seen.add(key)
            out.append(k)
    return out
