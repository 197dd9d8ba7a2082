"""The settled dose pile on the inhaler floor (docs/physics.md §6, paper Fig. 7).

:func:`build_pile` runs four stages, all seeded:

1. *Templates* -- a small set of distinct agglomerates is formed with the microscale
   formation (:func:`jaxdpi.scenarios.agglomerate.form_agglomerates`, one batched call)
   and reused across carriers, each copy randomly rotated. Forming one agglomerate per
   carrier would cost ~2.5 s each on a 2-core CPU (10 s per batch of four), i.e. hours
   for the paper's 1.3e4 carriers; with random rotations, a few templates already give
   every carrier a different API arrangement in the pile's frame.
   Representative agglomerates are seeded random subsets (n_api / N API of weight N,
   :func:`jaxdpi.coarse.representative_subset`) of the *full* templates, so a full and
   a representative pile of one seed are inserted with identical carriers.
   DPM (parcel) agglomerates are formed from the primary agglomerate scaled by N^(1/3):
   a carrier parcel of N^(1/3) d_carrier carrying n_api API parcels of N^(1/3) d_API.
2. *Insertion* -- each agglomerate, as a rigid body, is dropped vertically onto the cone
   base plane and the agglomerates already placed, and stops ``insert_gap`` above its
   first contact (exact sphere-sphere geometry, so neighbours start nanometres apart,
   not at the gap of an envelope sphere). Of ``candidates`` random drop points in the
   cone's base disk, the lowest resting place whose carrier centre lies inside the cone
   wins (a bottom-up fill). Bodies that would cut a wall are lifted out of it along +z
   (the round tube's floor rises off-axis). No overlaps by construction; checked.
3. *Settling* -- pure DEM (:class:`jaxdpi.dem.Simulation`): gravity along -z, cohesion
   on, no gas, until the kinetic-energy criterion below holds.
4. *Quench* -- velocities are set to zero; the kinetic energy at the stop is recorded.

Settle criterion: every ``check_time`` seconds the total kinetic energy
KE = sum(w m v^2 / 2 + w I omega^2 / 2) is compared with the reference
E_ref = n_carriers m_c g d_c (each carrier entity dropped by its own diameter). The pile
is settled when KE <= ``ke_tolerance`` E_ref at every check of the last
``settle_window`` seconds (and t >= ``settle_window``). The window matters: an
agglomerate that lands on one contact starts to tip over from rest, so a single low
reading right after a bounce says nothing; tipping takes ~sqrt(d_c / g) = 2.7 ms for a
70 um carrier, and the default window of 0.5 ms sees its energy rise above the tolerance
(measured: 1e-4 E_ref is passed ~60 us after the tipping starts). With the default
tolerance 1e-4 a 70 um carrier moves slower than about 0.4 mm/s. Not settled by
``max_settle_time``: RuntimeError.

Time scale: an agglomerate dropped on one contact tips over until it rests on three,
which takes a few ms (sqrt(d_c / g)); at the real modulus (dt ~ 3 ns) that is ~1e6 steps,
so pass softened parameters (:func:`jaxdpi.dem.softening.soften`) to settle quickly.

Walls: ``walls`` is any tuple of DEM walls (objects with ``distance(x) -> (d, n)``);
the default, :func:`tube_walls`, is the horizontal tube of the screen-haler (floor plane
z = 0 and a 7 mm cylinder along x with its axis at z = 3.5 mm). Swap in
``ScreenHalerGeometry().dem_walls()`` when it exists.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi import materials as mat
from jaxdpi.coarse import representative_subset
from jaxdpi.dem import (
    CylinderWall,
    DEMConfig,
    DEMParams,
    Particles,
    PlaneWall,
    Simulation,
    make_particles,
)
from jaxdpi.scenarios import agglomerate as ag
from jaxdpi.scenarios.dose import DoseSpec

TUBE_DIAMETER = 7e-3  # m, screen-haler horizontal tube (docs/physics.md §6)
TUBE_LENGTH = 45e-3  # m
RANDOM_CLOSE_PACKING = 0.64  # bound on the envelope packing fraction in the cone


@dataclasses.dataclass(frozen=True)
class Cone:
    """Right circular cone standing on a horizontal plane (SI units).

    Attributes:
        base_centre: (3,) centre of the base disk (m); the axis is vertical (+z).
        base_radius: base radius (m). height: apex height above the base (m).
    """

    base_centre: tuple = (39e-3, 0.0, 0.0)
    base_radius: float = 0.8e-3
    height: float = 1e-3

    def __post_init__(self):
        c = np.asarray(self.base_centre, float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"base_centre must be a finite 3-vector (m), got {self.base_centre!r}")
        for name in ("base_radius", "height"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} (cone, m) must be a finite number > 0, got {v!r}")

    @property
    def volume(self) -> float:
        """pi R^2 H / 3 (m^3)."""
        return math.pi * self.base_radius**2 * self.height / 3.0

    def radius_at(self, z):
        """Cone radius (m) at height(s) z (m); negative above the apex."""
        return self.base_radius * (1.0 - (np.asarray(z) - self.base_centre[2]) / self.height)

    def contains(self, x, margin=0.0):
        """(N,) bool: points x (N,3) (m) inside the cone, by at least ``margin`` (m)."""
        x = np.atleast_2d(np.asarray(x, float))
        c = np.asarray(self.base_centre, float)
        rho = np.hypot(x[:, 0] - c[0], x[:, 1] - c[1])
        return (x[:, 2] >= c[2] + margin) & (rho <= self.radius_at(x[:, 2]) - margin)


def fitted_cone(n_carriers, envelope_radius, fill=0.3, aspect=1.25, base_centre=(39e-3, 0.0, 0.0)):
    """A cone of the paper's shape (height / base radius = ``aspect``; docs/physics.md §6: 1 mm /
    0.8 mm) just big enough for ``n_carriers`` envelope spheres of radius r (m) at
    envelope packing fraction ``fill``.

    The section-6 cone holds at most ~1.8e3 agglomerates of 80 um (:func:`cone_capacity`),
    so a small dose dropped into it lies as a sparse single layer of isolated agglomerates
    on the floor, not as a heap; this cone makes a small dose a heap of the same shape.
    """
    if not 0 < fill < RANDOM_CLOSE_PACKING:
        raise ValueError(f"fill must be in (0, {RANDOM_CLOSE_PACKING}), got {fill}")
    volume = n_carriers * 4.0 / 3.0 * math.pi * envelope_radius**3 / fill
    radius = (3.0 * volume / (math.pi * aspect)) ** (1.0 / 3.0)
    return Cone(tuple(base_centre), radius, aspect * radius)


def tube_walls(diameter=TUBE_DIAMETER, length=TUBE_LENGTH, floor_z=0.0):
    """Floor plane z = floor_z and the horizontal round tube along +x (from x = 0).

    The tube's axis is at y = 0, z = floor_z + diameter / 2 (its lowest line is the floor).
    Returns a tuple (PlaneWall, CylinderWall).
    """
    r = 0.5 * diameter
    floor = PlaneWall((0.0, 0.0, floor_z), (0.0, 0.0, 1.0))
    tube = CylinderWall((0.0, 0.0, floor_z + r), (1.0, 0.0, 0.0), r, length)
    return floor, tube


def random_rotations(rng, n):
    """(n, 3, 3) uniformly random rotation matrices (unit quaternions from a normal law)."""
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


# ------------------------------------------------------------------ templates
def template_spec(dose: DoseSpec) -> ag.AgglomerateSpec:
    """Spec of the agglomerates whose geometry the pile uses (full templates for 'full'
    and 'representative'; the N^(1/3)-scaled agglomerate for 'parcel')."""
    s = float(dose.factor) ** (1.0 / 3.0) if dose.method == "parcel" else 1.0
    return ag.AgglomerateSpec(
        carrier_diameter=dose.carrier_diameter * s,
        api_diameter=dose.api_diameter * s,
        n_api=dose.n_api_per_carrier,
        density_carrier=dose.density_carrier,
        density_api=dose.density_api,
    )


def form_templates(dose: DoseSpec, n_templates: int, seed: int = 0, **form_kwargs) -> ag.Formed:
    """Form ``n_templates`` distinct agglomerates for a dose (one batched formation).

    Args:
        dose: DoseSpec. n_templates: integer >= 1. seed: int.
        form_kwargs: passed to :func:`jaxdpi.scenarios.agglomerate.form_agglomerates`.

    Returns:
        Formed, api_positions (n_templates, n_api, 3) m relative to the carrier.
    """
    if int(n_templates) != n_templates or n_templates < 1:
        raise ValueError(f"n_templates must be an integer >= 1, got {n_templates!r}")
    seeds = np.random.default_rng([seed, 0]).integers(0, 2**31 - 1, int(n_templates))
    return ag.form_agglomerates(template_spec(dose), seeds, **form_kwargs)


# ------------------------------------------------------------------ insertion
def _drop_height(body_x, body_r, floor_z, near_x, near_r, gap):
    """Lowest body offsets Z (K,) for K drop points: body_x (K,m,3) relative positions
    already shifted horizontally, body_r (m,), neighbours near_x (M,3), near_r (M,)."""
    z = floor_z + np.max(body_r + gap - body_x[..., 2], axis=-1)
    if near_x.shape[0]:
        dxy = body_x[:, :, None, :2] - near_x[None, None, :, :2]
        h2 = np.sum(dxy**2, -1)
        reach2 = (body_r[:, None] + near_r[None, :] + gap) ** 2
        lift = near_x[None, None, :, 2] + np.sqrt(np.maximum(reach2 - h2, 0.0)) - body_x[..., 2:3]
        lift = np.where(h2 < reach2, lift, -np.inf)
        z = np.maximum(z, lift.max(axis=(1, 2)))
    return z


def _wall_fn(walls):
    # (m,3) -> (n_walls, m) distances and (n_walls, m, 3) normals, one compiled call.
    def f(x):
        out = [w.distance(x) for w in walls]
        return jnp.stack([d for d, _ in out]), jnp.stack([n for _, n in out])

    return jax.jit(f)


def _lift_out_of_walls(x, r, walls_fn, gap, iterations=8):
    """Shift (m,3) body positions up until no particle is within r + gap of a wall.

    Returns (dz >= 0, ok). ``ok`` is False if a wall that faces down (a ceiling) or one
    that cannot be escaped by lifting is in the way.
    """
    dz = 0.0
    for _ in range(iterations):
        d, n = (np.asarray(a) for a in walls_fn(x + np.array([0.0, 0.0, dz])))
        pen = np.where(np.isfinite(d), r[None, :] + gap - d, -np.inf)
        k = np.unravel_index(np.argmax(pen), pen.shape)
        if pen[k] <= 0:
            return dz, True
        nz = n[k][2]
        if nz <= 0.05:
            return dz, False
        dz += pen[k] / nz * 1.000001 + 1e-12
    return dz, False


class _Placed:
    """Host-side store of the rigid bodies placed so far."""

    def __init__(self):
        self.centres, self.x, self.r, self.body = [], [], [], []

    def near(self, xy, reach):
        if not self.centres:
            return np.zeros((0, 3)), np.zeros(0)
        c = np.asarray(self.centres)
        d = np.hypot(c[:, 0] - xy[0], c[:, 1] - xy[1])
        idx = np.flatnonzero(d < reach)
        if idx.size == 0:
            return np.zeros((0, 3)), np.zeros(0)
        return np.concatenate([self.x[i] for i in idx]), np.concatenate([self.r[i] for i in idx])


def insert_bodies(
    rng, bodies, radii, cone: Cone, walls=(), *, gap=2e-9, candidates=16, max_tries=4000
):
    """Drop rigid bodies one by one into a cone; no overlaps, carrier centres in the cone.

    Args:
        rng: numpy Generator. bodies: list of (m_i,3) positions (m) relative to the body's
            carrier (index 0, at the origin), already rotated. radii: list of (m_i,) (m).
        cone: Cone. walls: DEM walls; bodies are lifted out of them.
        gap: surface gap (m) left above the first contact.
        candidates: drop points tried per body (the lowest valid one wins).
        max_tries: drop points tried per body before giving up.

    Returns:
        (n_bodies, 3) carrier centres (m).

    Raises:
        ValueError if the cone is full (says how many bodies fit) or the cone base lies
        inside a wall.
    """
    c0 = np.asarray(cone.base_centre, float)
    walls_fn = _wall_fn(tuple(walls)) if walls else None
    placed = _Placed()
    reach = 2.0 * max(float(np.max(np.linalg.norm(b, axis=1) + r)) for b, r in zip(bodies, radii))
    wall_rejects = 0
    for i, (b, r) in enumerate(zip(bodies, radii, strict=True)):
        best, tries = None, 0
        while best is None and tries < max_tries:
            k = candidates
            tries += k
            rho = cone.base_radius * np.sqrt(rng.uniform(size=k))
            phi = rng.uniform(0, 2 * np.pi, size=k)
            xy = c0[:2] + np.stack([rho * np.cos(phi), rho * np.sin(phi)], -1)
            order = []
            for j in range(k):
                near_x, near_r = placed.near(xy[j], reach)
                bx = b + np.r_[xy[j], 0.0]
                z = _drop_height(bx[None], r, c0[2], near_x, near_r, gap)[0]
                order.append((z, j, near_x, near_r))
            for z, j, near_x, near_r in sorted(order, key=lambda t: t[0]):
                centre = np.r_[xy[j], z]
                if walls_fn is not None:
                    dz, ok = _lift_out_of_walls(b + centre, r, walls_fn, gap)
                    if not ok:
                        wall_rejects += 1
                        continue
                    centre = centre + np.array([0.0, 0.0, dz])
                    if dz > 0 and near_x.shape[0] and _overlaps(b + centre, r, near_x, near_r):
                        continue
                if not cone.contains(centre[None])[0]:
                    continue
                best = centre
                break
        if best is None:
            if i == 0 and wall_rejects:
                raise ValueError(
                    "walls: every drop point in the cone's base disk puts the agglomerate "
                    "inside a wall; the cone (base_centre, base_radius) must lie inside the walls"
                )
            raise ValueError(
                f"dose: only {i} of {len(bodies)} carriers fit in the cone (base radius "
                f"{cone.base_radius * 1e3:.3g} mm, height {cone.height * 1e3:.3g} mm) by "
                "random drop insertion; lower the dose or enlarge the cone"
            )
        placed.centres.append(best)
        placed.x.append(b + best)
        placed.r.append(r)
    return np.asarray(placed.centres)


def _overlaps(x, r, near_x, near_r, tol=0.0):
    d = np.linalg.norm(x[:, None] - near_x[None], axis=-1)
    return bool(np.any(d < r[:, None] + near_r[None] - tol))


def cone_capacity(cone: Cone, envelope_radius: float) -> int:
    """Rough upper bound on the carriers of envelope radius r (m) whose centres fit in a
    cone: random close packing (0.64) of the envelope spheres in the cone enlarged by r
    (radius R + r, height H + r)."""
    r = envelope_radius
    volume = math.pi * (cone.base_radius + r) ** 2 * (cone.height + r) / 3.0
    return int(RANDOM_CLOSE_PACKING * volume / (4.0 / 3.0 * math.pi * r**3))


# ------------------------------------------------------------------ the pile
class Pile(NamedTuple):
    """A settled dose pile.

    Attributes:
        particles: Particles ready for a DEM run (x, v = omega = 0, radius, mass, weight,
            species, active, pid); carrier of agglomerate k, then its API, for each k.
        primaries: (n,) primaries each particle stands for (1 full; N for representative
            API; N for every DPM parcel, carriers included).
        agglomerate: (n,) agglomerate id of each particle (0 .. n_carriers - 1).
        inserted: (n, 3) positions at insertion, before settling (m).
        dose: the DoseSpec.
        stats: dict -- 'settle_time' (s, simulated), 'settle_steps', 'dt' (s),
            'ke_stop' (J), 'ke_reference' (J), 'ke_history' ((checks, 2): time s, KE J),
            'wall_per_step' (host s per DEM step, compilation excluded),
            'settled' (bool), 'n_templates', 'wall_form', 'wall_insert', 'wall_settle' (s
            of host time).
    """

    particles: Particles
    primaries: np.ndarray
    agglomerate: np.ndarray
    inserted: np.ndarray
    dose: DoseSpec
    stats: dict


def _bodies(dose: DoseSpec, formed: ag.Formed, rng, rep_rng):
    """Per carrier: (rotated template positions incl. the carrier, radii, kept mask)."""
    spec = template_spec(dose)
    n = dose.carrier_entities
    rot = random_rotations(rng, n)
    n_t = formed.api_positions.shape[0]
    radii = np.r_[spec.carrier_radius, np.full(spec.n_sim, spec.sim_api_radius)]
    bodies, keep = [], []
    for i in range(n):
        pos = np.vstack([np.zeros((1, 3)), formed.api_positions[i % n_t]]) @ rot[i].T
        bodies.append(pos)
        mask = np.ones(pos.shape[0], bool)
        if dose.method == "representative":
            idx = np.arange(spec.n_sim)
            chosen, _ = representative_subset(idx[:, None].astype(float), dose.factor, rep_rng)
            mask[1:] = False
            mask[1 + chosen[:, 0].astype(int)] = True
        keep.append(mask)
    return bodies, [radii] * n, keep


def assemble_pile_particles(dose: DoseSpec, centres, bodies, radii, keep):
    """Particles, primaries and agglomerate ids of the pile from the placed bodies."""
    x, r, sp, ids = [], [], [], []
    for k, (c, b, rr, m) in enumerate(zip(centres, bodies, radii, keep, strict=True)):
        x.append((b + c)[m])
        r.append(rr[m])
        s = np.full(m.sum(), mat.API)
        s[0] = mat.CARRIER
        sp.append(s)
        ids.append(np.full(m.sum(), k))
    x, r, sp, ids = (np.concatenate(a) for a in (x, r, sp, ids))
    car = sp == mat.CARRIER
    weight = np.where(car, 1.0, dose.api_weight)
    primaries = np.where(car, dose.carrier_primaries, dose.api_primaries)
    density = np.where(car, dose.density_carrier, dose.density_api)
    return make_particles(x, r, density, species=sp, weight=weight), primaries, ids


def kinetic_energy(p: Particles) -> float:
    """Total kinetic energy (J) of active particles, translation + rotation, w-weighted."""
    m = np.asarray(p.total_mass) * np.asarray(p.active)
    inertia = np.asarray(p.inertia * p.weight) * np.asarray(p.active)
    v2 = np.sum(np.asarray(p.v) ** 2, -1)
    w2 = np.sum(np.asarray(p.omega) ** 2, -1)
    return float(0.5 * np.sum(m * v2) + 0.5 * np.sum(inertia * w2))


def check_inside_walls(x, r, walls, tol=0.01):
    """Raise ValueError if a particle lies inside a wall (overlap > tol x its radius)."""
    for w_id, wall in enumerate(walls):
        d, _ = wall.distance(jnp.asarray(x))
        d = np.asarray(d)
        bad = np.isfinite(d) & (d < np.asarray(r) * (1.0 - tol))
        if np.any(bad):
            k = int(np.argmax(bad))
            raise ValueError(
                f"walls: particle {k} at {np.round(x[k] * 1e3, 4).tolist()} mm is inside wall "
                f"{w_id} ({type(wall).__name__}; distance {d[k]:.3g} m < radius {r[k]:.3g} m)"
            )


def build_pile(
    dose: DoseSpec,
    *,
    cone: Cone | None = None,
    walls=None,
    params: DEMParams | None = None,
    config: DEMConfig | None = None,
    seed: int = 0,
    n_templates: int | None = None,
    templates: ag.Formed | None = None,
    insert_gap: float = 2e-9,
    candidates: int = 16,
    dt: float | None = None,
    max_speed: float = 0.1,
    check_time: float = 20e-6,
    settle_window: float = 0.5e-3,
    max_settle_time: float = 20e-3,
    ke_tolerance: float = 1e-4,
    settle: bool = True,
    return_unsettled: bool = False,
    progress: bool = False,
) -> Pile:
    """Form, insert and settle the agglomerates of a dose in the pile cone.

    Args:
        dose: DoseSpec (method 'full', 'representative' or 'parcel'; integer N for
            'representative').
        cone: Cone (default: docs/physics.md §6, axis x = 39 mm, y = 0, floor z = 0,
            base radius 0.8 mm, height 1 mm).
        walls: tuple of DEM walls (default :func:`tube_walls`).
        params: DEMParams with gravity (default the paper's Table 2, g = 9.81 m/s^2 along
            -z). config: DEMConfig (default: cohesion on).
        seed: seeds templates, rotations, insertion and representative subsets.
        n_templates: distinct agglomerates formed (default min(carriers, 8)).
        templates: already formed templates (:func:`form_templates`) to reuse.
        insert_gap: gap (m) above the first contact at insertion.
        candidates: drop points per agglomerate (lowest valid wins).
        dt: DEM step (s); None takes the advisor's value at ``max_speed`` (m/s).
        check_time, settle_window, max_settle_time, ke_tolerance: settle criterion
            (module docstring); s, s, s, fraction of E_ref.
        settle: False stops after insertion (stats then hold no settling).
        return_unsettled: return an unsettled pile at ``max_settle_time`` (stats
            'settled' False) instead of raising.

    Returns:
        Pile.

    Raises:
        ValueError (bad input, before any DEM work: dose too big for the cone, cone inside
        a wall, representative N not an integer divisor); RuntimeError if the pile does
        not settle by ``max_settle_time``.
    """
    if not isinstance(dose, DoseSpec):
        raise ValueError(f"dose must be a DoseSpec, got {type(dose).__name__}")
    cone = Cone() if cone is None else cone
    walls = tube_walls() if walls is None else tuple(walls)
    if dose.method == "representative" and float(dose.factor) != int(dose.factor):
        raise ValueError(
            f"factor (coarsening factor N = {dose.factor}) must be an integer dividing the API "
            f"count per carrier ({dose.n_api_per_carrier}) for a pile"
        )
    for name, v in (
        ("insert_gap", insert_gap),
        ("check_time", check_time),
        ("max_settle_time", max_settle_time),
        ("ke_tolerance", ke_tolerance),
    ):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    if not 0 <= settle_window <= max_settle_time:
        raise ValueError(
            f"settle_window must be in [0, max_settle_time = {max_settle_time}] s, got {settle_window}"
        )
    if int(candidates) != candidates or candidates < 1:
        raise ValueError(f"candidates must be an integer >= 1, got {candidates!r}")
    spec = template_spec(dose)
    envelope = spec.carrier_radius + 2.0 * spec.sim_api_radius
    cap = cone_capacity(cone, envelope)
    n = dose.carrier_entities
    if n > cap:
        raise ValueError(
            f"dose: {n} carriers do not fit in the cone (base radius {cone.base_radius * 1e3:.3g} "
            f"mm, height {cone.height * 1e3:.3g} mm): at most about {cap} carriers of "
            f"{2 * envelope * 1e6:.3g} um (with API) fit; lower the dose or enlarge the cone"
        )
    t0 = time.perf_counter()
    if templates is None:
        n_t = min(n, 8) if n_templates is None else n_templates
        templates = form_templates(dose, n_t, seed)
    elif templates.api_positions.shape[1] != spec.n_sim:
        raise ValueError(
            f"templates hold {templates.api_positions.shape[1]} API per carrier, the dose "
            f"needs {spec.n_sim}"
        )
    t1 = time.perf_counter()
    bodies, radii, keep = _bodies(
        dose, templates, np.random.default_rng([seed, 1]), np.random.default_rng([seed, 2])
    )
    centres = insert_bodies(
        np.random.default_rng([seed, 3]),
        bodies,
        radii,
        cone,
        walls,
        gap=insert_gap,
        candidates=int(candidates),
    )
    particles, primaries, ids = assemble_pile_particles(dose, centres, bodies, radii, keep)
    check_inside_walls(np.asarray(particles.x), np.asarray(particles.radius), walls)
    inserted = np.asarray(particles.x)
    t2 = time.perf_counter()
    stats = {
        "n_templates": int(templates.api_positions.shape[0]),
        "wall_form": t1 - t0,
        "wall_insert": t2 - t1,
        "settled": False,
    }
    if settle:
        particles, settle_stats = settle_pile(
            particles,
            dose,
            walls,
            params=params,
            config=config,
            dt=dt,
            max_speed=max_speed,
            check_time=check_time,
            settle_window=settle_window,
            max_settle_time=max_settle_time,
            ke_tolerance=ke_tolerance,
            return_unsettled=return_unsettled,
            progress=progress,
        )
        stats.update(settle_stats)
    return Pile(particles, primaries, ids, inserted, dose, stats)


def settle_pile(
    particles: Particles,
    dose: DoseSpec,
    walls,
    *,
    params=None,
    config=None,
    dt=None,
    max_speed=0.1,
    check_time=20e-6,
    settle_window=0.5e-3,
    max_settle_time=20e-3,
    ke_tolerance=1e-4,
    return_unsettled=False,
    progress=False,
):
    """Pure-DEM settling under gravity with cohesion until the KE criterion holds.

    ``return_unsettled``: at ``max_settle_time`` return the state reached (stats
    'settled' False, velocities kept) instead of raising RuntimeError.

    Returns:
        (Particles, quenched once settled; stats dict: see :class:`Pile`).
    """
    t0 = time.perf_counter()
    params = DEMParams.create() if params is None else params
    config = DEMConfig() if config is None else config
    g = float(np.linalg.norm(np.asarray(params.gravity)))
    if not g > 0:
        raise ValueError("params.gravity must be non-zero to settle a pile")
    sim = Simulation(particles, params, walls=walls, config=config, dt=dt, max_speed=max_speed)
    d_c = dose.carrier_sim_diameter
    e_ref = dose.carrier_entities * dose.density_carrier * math.pi * d_c**3 / 6.0 * g * d_c
    chunk = max(1, int(round(check_time / sim.dt)))
    max_checks = int(math.ceil(max_settle_time / (chunk * sim.dt)))
    state = sim.init_state()
    history = [(0.0, 0.0)]
    walls_at = [time.perf_counter()]
    settled = False
    for _ in range(max_checks):
        state = sim.run(state, chunk, chunk_steps=chunk)
        t = float(state.time)
        ke = kinetic_energy(state.particles)
        history.append((t, ke))
        walls_at.append(time.perf_counter())
        if progress:
            print(
                f"pile settle: wall {time.perf_counter() - t0:.1f} s, step {int(state.step)}, t = {t * 1e3:.4f} ms, KE = {ke:.3e} J ({ke / e_ref:.2e} E_ref)"
            )
        recent = [e for (s, e) in history[1:] if s >= t - settle_window - 0.5 * sim.dt]
        if t >= settle_window - 0.5 * sim.dt and max(recent) <= ke_tolerance * e_ref:
            settled = True
            break
    if not settled and not return_unsettled:
        raise RuntimeError(
            f"pile did not settle by max_settle_time = {max_settle_time} s: KE = "
            f"{history[-1][1]:.3g} J, criterion {ke_tolerance * e_ref:.3g} J "
            f"(ke_tolerance x E_ref); raise max_settle_time or soften the parameters"
        )
    p = state.particles
    if settled:
        p = eqx.tree_at(lambda q: (q.v, q.omega), p, (jnp.zeros_like(p.v), jnp.zeros_like(p.omega)))
    stats = {
        "settled": settled,
        "settle_time": history[-1][0],
        "settle_steps": int(state.step),
        "dt": sim.dt,
        "ke_stop": history[-1][1],
        "ke_reference": e_ref,
        "ke_history": np.asarray(history),
        "wall_settle": time.perf_counter() - t0,
        # host seconds per DEM step after the first check (which includes compilation)
        "wall_per_step": (walls_at[-1] - walls_at[1]) / max(1, (len(walls_at) - 2) * chunk)
        if len(walls_at) > 2
        else float("nan"),
    }
    return p, stats
