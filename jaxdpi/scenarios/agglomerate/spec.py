"""What an agglomerate is made of, and where its API go.

:class:`AgglomerateSpec` (sizes, densities, API count, coarsening), the API count of a
mass fraction (:func:`api_count`), the monolayer bound (:func:`check_monolayer`), random
sequential insertion of the API around the carrier (:func:`insert_api`) and the
particles of one agglomerate (:func:`agglomerate_particles`: carrier index 0, then API).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from jaxdpi import materials as mat
from jaxdpi.coarse import check_coarsening_factor
from jaxdpi.dem import make_particles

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
