"""Host driver: allocation, validation, chunked runs, rebuilds, overflow and NaN checks.

``Simulation`` is the user-facing object; everything it runs is the pure, jit-compiled
code in :mod:`jaxdpi.dem.integrate`. Between compiled chunks (never inside ``jit``) it
rebuilds neighbour lists, reallocates lists that overflowed, checks the state for
NaN/Inf (the chunk loop is :mod:`jaxdpi.dem.chunks`, the checks :mod:`jaxdpi.dem.checks`).
It does no I/O: progress bars and checkpoints are :mod:`jaxdpi.runner`'s.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem import checks, chunks, integrate, packed, threads
from jaxdpi.dem.checks import _OVERLAP, _OVERLAP_BATCH, NonFiniteStateError
from jaxdpi.dem.integrate import DEMState
from jaxdpi.dem.neighbors import allocate_pair_lists, allocate_wall_lists, build, resize_wall_list
from jaxdpi.dem.neighbors.sizing import _resize, rounded_capacity
from jaxdpi.dem.params import DEMConfig, DEMParams, broadcast_params, validate_params
from jaxdpi.dem.particles import Particles
from jaxdpi.dem.timestep import advise, check_time_step

__all__ = ["NonFiniteStateError", "Simulation", "broadcast_params"]


_ADVANCE = jax.jit(integrate.advance, static_argnums=(1,))
_ADVANCE_BATCH = jax.jit(integrate.advance_batch, static_argnums=(1,))
_ADVANCE_PACKED = jax.jit(packed.advance_packed, static_argnums=(1,))
BATCH_LAYOUTS = packed.BATCH_LAYOUTS
_REBUILD_BATCH = jax.jit(jax.vmap(integrate.rebuild_lists, in_axes=(None, 0)))
_REFRESH = jax.jit(integrate.refresh_forces, static_argnums=(1,))
_REFRESH_BATCH = jax.jit(
    jax.vmap(integrate.refresh_forces, in_axes=(0, None, None, 0, None)), static_argnums=(1,)
)
# the pair count each member would need with the given lists (for head-room sizing)
_COUNT_BATCH = jax.jit(jax.vmap(build, in_axes=(None, 0)))


class Simulation:
    """A DEM system: particles' layout, walls, parameters, static config and time step.

    Args:
        particles: Particles fixing the layout (species, sizes) used for allocation.
        params: DEMParams (default: the paper's Table 2).
        walls: tuple of wall objects (see :mod:`jaxdpi.dem.walls`).
        config: DEMConfig.
        dt: time step (s); None picks the advisor's recommended value.
        max_speed: largest impact speed expected (m/s), for the time-step check.
        overlap_tolerance: largest initial overlap allowed, as a fraction of the smaller
            radius of the pair (walls: of the particle radius).
        batch_layout: how :meth:`run_batch` steps a batch. ``"packed"``: the members as
            one system (:mod:`jaxdpi.dem.packed`; needs one parameter set for all
            members). ``"vmap"``: ``vmap`` over the members. ``"auto"`` (default):
            packed when the members share their parameters and the batch is on one
            device, else vmap. Both give the same trajectories up to round-off.
        batch_threads: in how many parts :meth:`run_batch` advances a batch at once, one
            host thread each (:mod:`jaxdpi.dem.threads`): an int >= 1, or ``"auto"``
            (default: on the CPU one part more than the usable cores, at least 4 members
            each; one part on one core, on a GPU or for a sharded batch). Parts agree with the whole batch up
            to round-off.

    Raises:
        ValueError / UnsafeTimeStepError for bad input, naming the parameter.
    """

    def __init__(
        self,
        particles: Particles,
        params: DEMParams | None = None,
        walls=(),
        config: DEMConfig = DEMConfig(),
        dt=None,
        max_speed=1.0,
        overlap_tolerance=0.01,
        batch_layout="auto",
        batch_threads="auto",
    ):
        if batch_layout not in BATCH_LAYOUTS:
            raise ValueError(
                f"batch_layout must be one of {', '.join(map(repr, BATCH_LAYOUTS))}, "
                f"got {batch_layout!r}"
            )
        self.batch_layout = batch_layout
        self.batch_threads = threads.check_threads(batch_threads)
        self.params = DEMParams.create() if params is None else params
        validate_params(self.params)
        if dt is None:  # no step given: take the advisor's recommendation
            self.timing = advise(particles, self.params, max_speed)
            dt = self.timing["recommended_dt"]
        else:
            self.timing = check_time_step(dt, particles, self.params, max_speed)
        self.dt = float(dt)
        if not overlap_tolerance >= 0:
            raise ValueError(f"overlap_tolerance must be >= 0, got {overlap_tolerance}")
        self.particles = particles
        self.walls = tuple(walls)
        self.config = config
        self.overlap_tolerance = float(overlap_tolerance)
        # Compiled programs are shared by all Simulations: a new Simulation of the same
        # layout, config and walls reuses them instead of compiling again.
        self._advance = _ADVANCE
        self._advance_batch = _ADVANCE_BATCH
        self._advance_packed = _ADVANCE_PACKED
        self._rebuild_batch = _REBUILD_BATCH
        self._refresh = _REFRESH
        self._refresh_batch = _REFRESH_BATCH
        self._overlap = _OVERLAP
        self.rebuild_count = 0  # host-side list rebuilds so far (diagnostics)
        self.regrow_count = 0  # rebuilds that had to enlarge a list

    # ------------------------------------------------------------------ set-up
    @property
    def reach(self) -> float:
        return self.config.cohesion_range if self.config.cohesion else 0.0

    def init_state(self, particles: Particles | None = None, params=None) -> DEMState:
        """Allocate lists, check initial overlaps and compute the initial forces."""
        p = self.particles if particles is None else particles
        params = self.params if params is None else params
        state = self._allocated(p)
        self._check_overlaps(state)
        return self._refresh(params, self.config, self.walls, state, self.dt)

    def _allocated(self, p: Particles) -> DEMState:
        """A state at ``p`` with its lists allocated and built, forces not yet computed."""
        lists = allocate_pair_lists(
            p,
            interactions=self.config.interactions,
            reach=self.reach,
            skin=self.config.skin,
            method=self.config.neighbor_method,
            margin=self.config.capacity_margin,
        )
        wall_lists = tuple(
            allocate_wall_lists(
                p,
                (wall,),
                reach=self.config.cohesion_range if wall.cohesive else 0.0,
                skin=self.config.skin,
                margin=self.config.capacity_margin,
            )[0]
            for wall in self.walls
        )
        n = p.x.shape[0]
        state = DEMState(
            particles=p,
            force=jnp.zeros((n, 3)),
            torque=jnp.zeros((n, 3)),
            pair_lists=lists,
            wall_lists=wall_lists,
            x_build=p.x,
            external_force=jnp.zeros((n, 3)),
            step=jnp.zeros((), jnp.int64),
            time=jnp.zeros(()),
            overflow=jnp.zeros((), bool),
        )
        return state

    def init_batch(self, particles_list, params_batch=None, headroom=None) -> DEMState:
        """Stacked states for a batch: one Particles per member (same layout).

        Member 0 allocates the lists; one batched rebuild then sizes them for the most
        demanding member (one compilation for the whole batch).

        Args:
            particles_list: B ``Particles`` with equal shapes and species.
            params_batch: ``DEMParams`` with a leading axis B (default: ``self.params``
                broadcast).
            headroom: optional factor >= 1. Pair lists are then allocated with
                ``headroom`` x the largest initial need (+32 entries) and wall lists for
                every particle, so batches whose members spread out (impacts, breakage)
                rarely stop to grow their lists.
        """
        particles_list = list(particles_list)
        ref = particles_list[0]
        for k, p in enumerate(particles_list):
            if p.x.shape != ref.x.shape or not np.array_equal(
                np.asarray(p.species), np.asarray(ref.species)
            ):
                raise ValueError(f"batch member {k} has a different particle layout from member 0")
        if headroom is not None and not headroom >= 1.0:
            raise ValueError(f"headroom must be >= 1 (or None), got {headroom!r}")
        # Member 0's lists set the layout; overlaps and forces are checked and computed
        # batched below, for every member at once (no single-member programs to compile).
        first = self._allocated(particles_list[0])
        size = len(particles_list)
        stacked_p = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *particles_list)
        if headroom is not None:
            first = self._presized(first, stacked_p, headroom)
        states = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (size,) + a.shape), first)
        states = eqx.tree_at(lambda s: (s.particles, s.x_build), states, (stacked_p, stacked_p.x))
        states = self.rebuild(states, batched=True)
        worst, where = _OVERLAP_BATCH(states, self.walls)
        k = int(np.argmax(np.asarray(worst)))
        checks.check_overlap(worst[k], where[k], self.overlap_tolerance, f"batch member {k}: ")
        if params_batch is None:
            params_batch = broadcast_params(self.params, size)
        return self._refresh_batch(params_batch, self.config, self.walls, states, self.dt)

    @staticmethod
    def _presized(state: DEMState, stacked_particles, headroom: float) -> DEMState:
        """``state`` with pair lists sized ``headroom`` x the largest need over the
        stacked members (+32, at most every pair) and wall lists for every particle.

        The need counts at least one pair per two query particles: configurations of
        one recipe (agglomerates of 130 API list 63-78 API-API pairs) then get one
        list shape, and a run of one after another compiles its programs once."""
        n = state.particles.x.shape[0]
        lists = []
        for pl in state.pair_lists:
            need = int(np.max(np.asarray(_COUNT_BATCH(pl, stacked_particles).count)))
            need = max(need, pl.query.shape[0] // 2)
            most = pl.query.shape[0] * pl.target.shape[0]
            # rounded: members of one recipe then share shapes (and compiled programs)
            cap = min(
                rounded_capacity(np.ceil(need * headroom) + 32),
                most if not pl.half else most // 2 + 1,
            )
            lists.append(_resize(pl, n, max(cap, 8), pl.per_column))
        walls = tuple(resize_wall_list(wl, n, n) for wl in state.wall_lists)
        return eqx.tree_at(lambda s: (s.pair_lists, s.wall_lists), state, (tuple(lists), walls))

    def _check_overlaps(self, state):
        worst, where = self._overlap(state, self.walls)
        checks.check_overlap(worst, where, self.overlap_tolerance)

    # ------------------------------------------------------------------ running
    def run(
        self,
        state: DEMState,
        n_steps: int,
        params=None,
        chunk_steps=5000,
        on_chunk=None,
        progress=None,
        checkpoint=None,
    ):
        """Advance ``state`` by ``n_steps`` steps (host-driven chunks of ``chunk_steps``).

        ``on_chunk(state)``, if given, is called after every chunk. The DEM core draws no
        progress bar and writes no checkpoint: for those use
        ``jaxdpi.runner.run_dem(sim, state, n_steps, checkpoint=path)``.
        """
        if progress or checkpoint is not None:
            raise TypeError(
                "Simulation.run draws no progress bar and writes no checkpoint (the DEM core "
                "does no I/O): use jaxdpi.runner.run_dem(sim, state, n_steps, progress=True, "
                "checkpoint=path)"
            )
        params = self.params if params is None else params
        return self._drive(state, n_steps, params, False, chunk_steps, on_chunk)

    def run_batch(self, states: DEMState, n_steps: int, params_batch, chunk_steps=5000):
        """Advance a stacked batch of states (see :meth:`init_batch`) with batched params,
        in :attr:`batch_threads` parts at once."""
        validate_params(params_batch)
        n_members = int(np.asarray(states.step).shape[0])
        n_parts = threads.parts_for(self.batch_threads, n_members, states)
        if n_parts == 1:
            return self._drive(states, n_steps, params_batch, True, chunk_steps, None)
        import concurrent.futures

        parts = threads.split(states, params_batch, n_parts)
        with concurrent.futures.ThreadPoolExecutor(len(parts)) as pool:
            futures = [
                pool.submit(self._drive, s, n_steps, p, True, chunk_steps, None)
                for s, p, _ in parts
            ]
            done = [f.result() for f in futures]
        return threads.join([(d, n) for d, (_, _, n) in zip(done, parts, strict=True)], self)

    def _drive(self, state, n_steps, params, batched, chunk_steps, on_chunk):
        n_steps = int(n_steps)
        if n_steps < 0:
            raise ValueError(f"n_steps must be >= 0, got {n_steps}")
        if not chunk_steps >= 1:
            raise ValueError(f"chunk_steps must be >= 1, got {chunk_steps}")
        target = int(np.max(np.asarray(state.step))) + n_steps
        state = self.prepare(state, params, batched)
        advance = self.chunk_fn(params, chunk_steps, target=target, batched=batched)
        while np.any(np.asarray(state.step) < target):
            state = advance(state)
            if on_chunk is not None:
                on_chunk(state)
        return state

    def prepare(self, state: DEMState, params=None, batched=False) -> DEMState:
        """``state`` with its forces recomputed with ``params``, ready for a run.

        The stored forces belong to whatever parameters made them; the first half kick
        must use these parameters' forces (a no-op when they are the same).
        """
        params = self.params if params is None else params
        if batched:
            if np.unique(np.asarray(state.step)).size > 1:
                raise ValueError(
                    "the members of a batch must be at the same step (they advance in lock-step)"
                )
            return self._refresh_batch(params, self.config, self.walls, state, self.dt)
        return self._refresh(params, self.config, self.walls, state, self.dt)

    def chunk_fn(self, params, chunk_steps: int, *, target: int, batched=False):
        """``advance_chunk(state) -> state``: ``chunk_steps`` steps (fewer at ``target``).

        Between compiled calls (host side) it checks the state for NaN/Inf and rebuilds
        the neighbour lists when a particle moved half the skin, growing lists that
        overflow. ``state`` must have been through :meth:`prepare`. This is the
        ``advance_chunk`` that :func:`jaxdpi.runner.drive` drives.
        """
        params = self.params if params is None else params
        return chunks.chunk_loop(self, params, chunk_steps, target, batched)

    def rebuild(self, state: DEMState, batched=False) -> DEMState:
        """Rebuild all lists at the current positions, reallocating any that overflow."""
        self.rebuild_count += 1
        if batched:
            new = self._rebuild_batch(self.walls, state)
        else:  # through the staged list builds (faster on CPU)
            new = chunks.rebuild_host(self.walls, state)
        if not bool(np.any(np.asarray(new.overflow))):
            return new
        self.regrow_count += 1
        return chunks.grow_lists(state, self.walls, self.config.capacity_margin, batched)

    def check_finite(self, state: DEMState):
        """Raise NonFiniteStateError naming the step, batch member and particle."""
        checks.check_finite(state)

    # ------------------------------------------------------------------ differentiable
    def rollout_fn(self, n_steps: int, chunk: int = 100):
        """Pure ``f(params, state) -> state`` for ``jit``/``grad``/``vmap`` (in-loop rebuilds).

        After calling it, check ``state.overflow`` on the host; if True, call
        :meth:`rebuild` on the initial state to grow the lists and run again.
        """
        config, walls, dt = self.config, self.walls, self.dt

        def f(params, state):
            return integrate.rollout(params, config, walls, state, n_steps, dt, chunk)

        return f
