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

The observation needs no N x N array (so ~2000 API per carrier fit): clusters come from
the DEM pair lists, the escape test runs over its candidates only (see
:mod:`._impact_observe` for why the lists alone cannot decide it).

Layout: :mod:`._impact_setup` (ImpactSpec, start geometry, the cached Simulation),
:mod:`._impact_observe` (clusters from the pair lists, DF/FPF, the escape rule),
:mod:`._impact_run` (the batched run loop, checkpoints and resume). The public names
are re-exported here.
"""

from jaxdpi.scenarios._impact_observe import _observe_fn
from jaxdpi.scenarios._impact_run import ImpactResult, run_impact_members, run_impacts
from jaxdpi.scenarios._impact_setup import (
    PAIR_SEED_OFFSET,
    TARGETS,
    ImpactSpec,
    _impact_simulation,
    _stiffness_key,
    carrier_indices,
    check_speeds,
    impact_simulation,
    pair_impact_particles,
    wall_impact_particles,
)

__all__ = [
    "PAIR_SEED_OFFSET",
    "TARGETS",
    "ImpactResult",
    "ImpactSpec",
    "carrier_indices",
    "check_speeds",
    "pair_impact_particles",
    "run_impact_members",
    "run_impacts",
    "wall_impact_particles",
    "_impact_simulation",
    "impact_simulation",
    "_observe_fn",
    "_stiffness_key",
]
