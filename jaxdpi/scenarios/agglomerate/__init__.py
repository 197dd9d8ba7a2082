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

Modules: :mod:`~.spec` (:class:`AgglomerateSpec`, API counts, insertion, particles),
:mod:`~.formation` (:func:`form_agglomerates`, :func:`resettle_agglomerates`: the
formation protocol), :mod:`~.positions` (given positions, XYZ files).
"""

from jaxdpi.scenarios.agglomerate.formation import (
    Formed,
    contact_stats,
    form_agglomerates,
    formation_params,
    resettle_agglomerates,
    separation_work,
)
from jaxdpi.scenarios.agglomerate.positions import (
    agglomerate_from_positions,
    read_positions,
    write_xyz,
)
from jaxdpi.scenarios.agglomerate.spec import (
    AgglomerateSpec,
    agglomerate_particles,
    api_count,
    check_monolayer,
    insert_api,
    monolayer_capacity,
)

__all__ = [
    "AgglomerateSpec",
    "Formed",
    "agglomerate_from_positions",
    "agglomerate_particles",
    "api_count",
    "check_monolayer",
    "contact_stats",
    "form_agglomerates",
    "formation_params",
    "insert_api",
    "monolayer_capacity",
    "read_positions",
    "resettle_agglomerates",
    "separation_work",
    "write_xyz",
]
