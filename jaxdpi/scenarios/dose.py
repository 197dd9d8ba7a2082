"""Dose bookkeeping: carriers, API per carrier and the entity counts of each method.

A dose is given as a carrier mass (mg) or a carrier count, with the carrier and API
diameters, densities (paper Table 2: 1520 kg/m^3 both) and the API mass fraction
m_API / (m_API + m_carrier) (paper: 0.045). :class:`DoseSpec` turns it into

- the primary counts: carriers, API per carrier (:func:`agglomerate.api_count`), all API;
- the simulated entities for a method (Liu et al. 2021, section 3.3, docs/physics.md §4):

  ``full``            N = 1: every carrier and every API;
  ``representative``  all carriers; n_api / N API of weight N per carrier (N must divide
                      the API count per carrier);
  ``parcel``          Discrete Parcel Method: ceil(n_carriers / N) carrier parcels of
                      diameter N^(1/3) d_carrier, each holding the API of N carriers as
                      n_api parcels of N primaries (diameter N^(1/3) d_API), so a parcel
                      agglomerate is the primary agglomerate scaled by N^(1/3).

Dose mass basis. The paper's "3.5 mg" with 1.3e4 carriers (Table 4) is the carrier
mass: 3.5 mg of 70 um carriers at 1520 kg/m^3 is 12,821 carriers, while 3.5 mg of
formulation (carriers + 4.5 % API) would be 12,246 (1.2e4). ``mass_basis`` chooses.

Paper tables. Every entry of Tables 4 and 5 follows from 1.3e4 carriers and 130 (5 um)
or 2000 (2 um) API per carrier -- the mass-derived 12,821 and 129 / 2021 rounded to two
significant figures -- with carrier parcels rounded up (33 parcels at N = 400; 12,821
carriers would give 8.2e2 instead of the printed 8.3e2 at N = 15.625).
:func:`paper_table` rebuilds them that way.
"""

from __future__ import annotations

import dataclasses
import math

from jaxdpi import materials as mat
from jaxdpi.scenarios.agglomerate import api_count

METHODS = ("full", "representative", "parcel")


def _positive(name, value, unit=""):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0{unit}, got {value!r}")


def round_sig(x: float, digits: int = 2) -> float:
    """x rounded to ``digits`` significant figures (the paper's printed precision)."""
    if x == 0:
        return 0.0
    return round(x, digits - 1 - int(math.floor(math.log10(abs(x)))))


def carrier_mass(diameter: float, density: float) -> float:
    """Mass (kg) of one carrier sphere of diameter (m) and density (kg/m^3)."""
    return density * math.pi * diameter**3 / 6.0


@dataclasses.dataclass(frozen=True)
class DoseSpec:
    """A dose and the method that simulates it (SI units, dose mass in mg).

    Exactly one of ``dose_mg`` and ``n_carriers`` is given.

    Attributes:
        dose_mg: dose mass (mg), > 0; see ``mass_basis``.
        n_carriers: number of primary carriers, integer >= 1.
        carrier_diameter, api_diameter: primary diameters (m), api < carrier.
        density_carrier, density_api: kg/m^3, > 0.
        mass_fraction: API mass fraction m_API / (m_API + m_carrier), in (0, 1).
        api_per_carrier: API primaries per carrier; None derives it from the mass
            fraction (:func:`jaxdpi.scenarios.agglomerate.api_count`).
        method: 'full', 'representative' or 'parcel'.
        factor: coarsening factor N >= 1 (1 for 'full'). Representative: n_api / N must
            be an integer (N may be a fraction such as 130/7). Parcel: any N >= 1.
        mass_basis: 'carrier' (dose_mg is the carrier mass, as the paper's counts imply)
            or 'formulation' (carriers + API).

    Raises:
        ValueError naming the parameter and its allowed range.
    """

    dose_mg: float | None = None
    n_carriers: int | None = None
    carrier_diameter: float = mat.PAPER_CARRIER_DIAMETER
    api_diameter: float = mat.PAPER_API_DIAMETER
    density_carrier: float = mat.PAPER_DENSITY
    density_api: float = mat.PAPER_DENSITY
    mass_fraction: float = 0.045
    api_per_carrier: int | None = None
    method: str = "full"
    factor: float = 1
    mass_basis: str = "carrier"

    def __post_init__(self):
        if (self.dose_mg is None) == (self.n_carriers is None):
            raise ValueError("give exactly one of dose_mg (mg) and n_carriers")
        if self.dose_mg is not None:
            _positive("dose_mg", self.dose_mg, " mg")
        if self.n_carriers is not None and (
            int(self.n_carriers) != self.n_carriers or self.n_carriers < 1
        ):
            raise ValueError(f"n_carriers must be an integer >= 1, got {self.n_carriers!r}")
        for name in ("carrier_diameter", "api_diameter"):
            _positive(name, getattr(self, name), " m")
        for name in ("density_carrier", "density_api"):
            _positive(name, getattr(self, name), " kg/m^3")
        if not self.api_diameter < self.carrier_diameter:
            raise ValueError(
                f"api_diameter must be < carrier_diameter ({self.carrier_diameter} m), "
                f"got {self.api_diameter} m"
            )
        if not (isinstance(self.mass_fraction, (int, float)) and 0 < self.mass_fraction < 1):
            raise ValueError(f"mass_fraction must be in (0, 1), got {self.mass_fraction!r}")
        if self.api_per_carrier is not None and (
            int(self.api_per_carrier) != self.api_per_carrier or self.api_per_carrier < 1
        ):
            raise ValueError(
                f"api_per_carrier must be an integer >= 1 (or None), got {self.api_per_carrier!r}"
            )
        if self.mass_basis not in ("carrier", "formulation"):
            raise ValueError(
                f"mass_basis must be 'carrier' or 'formulation', got {self.mass_basis!r}"
            )
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if not (isinstance(self.factor, (int, float)) and math.isfinite(self.factor)):
            raise ValueError(f"factor (coarsening factor N) must be a number, got {self.factor!r}")
        if self.method == "full" and self.factor != 1:
            raise ValueError(
                f"factor (coarsening factor N) must be 1 for method 'full', got {self.factor}"
            )
        if not self.factor >= 1:
            raise ValueError(f"factor (coarsening factor N) must be >= 1, got {self.factor}")
        if self.method == "representative":
            k = self.api_per_carrier_sim
            if abs(k * self.factor - self.n_api_per_carrier) > 1e-9 * self.n_api_per_carrier:
                divisors = [
                    d
                    for d in range(1, self.n_api_per_carrier + 1)
                    if self.n_api_per_carrier % d == 0
                ]
                raise ValueError(
                    f"factor (coarsening factor N = {self.factor}) does not divide the API count "
                    f"per carrier ({self.n_api_per_carrier}); integer choices: {divisors}"
                )

    # ------------------------------------------------------------------ primaries
    @property
    def n_api_per_carrier(self) -> int:
        """API primaries per carrier."""
        if self.api_per_carrier is not None:
            return int(self.api_per_carrier)
        return api_count(
            self.mass_fraction,
            self.carrier_diameter,
            self.api_diameter,
            self.density_carrier,
            self.density_api,
        )

    @property
    def n_carriers_primary(self) -> int:
        """Primary carriers in the dose (the dose mass divided by one carrier's, rounded)."""
        if self.n_carriers is not None:
            return int(self.n_carriers)
        per = carrier_mass(self.carrier_diameter, self.density_carrier)
        if self.mass_basis == "formulation":
            api = self.n_api_per_carrier * carrier_mass(self.api_diameter, self.density_api)
            per = per + api
        return max(1, round(self.dose_mg * 1e-6 / per))

    @property
    def n_api_primary(self) -> int:
        """All API primaries in the dose."""
        return self.n_carriers_primary * self.n_api_per_carrier

    @property
    def carrier_mass_mg(self) -> float:
        """Carrier mass of the dose (mg)."""
        return (
            self.n_carriers_primary
            * carrier_mass(self.carrier_diameter, self.density_carrier)
            * 1e6
        )

    # ------------------------------------------------------------------ entities
    @property
    def api_per_carrier_sim(self) -> int:
        """Simulated API (or API parcels) per simulated carrier (or carrier parcel)."""
        if self.method == "representative":
            return max(1, round(self.n_api_per_carrier / self.factor))
        return self.n_api_per_carrier

    @property
    def carrier_entities(self) -> int:
        """Simulated carriers (carrier parcels for 'parcel': ceil(n_carriers / N))."""
        if self.method == "parcel":
            # Rounded up so that every primary carrier has a parcel (paper: 33 at N = 400).
            return max(1, math.ceil(self.n_carriers_primary / self.factor - 1e-9))
        return self.n_carriers_primary

    @property
    def api_entities(self) -> int:
        """Simulated API entities (representative API or API parcels)."""
        return self.carrier_entities * self.api_per_carrier_sim

    @property
    def carrier_primaries(self) -> float:
        """Primary carriers per simulated carrier entity (N for parcels, else 1)."""
        return float(self.factor) if self.method == "parcel" else 1.0

    @property
    def api_primaries(self) -> float:
        """Primary API per simulated API entity (N, or 1 for 'full')."""
        return float(self.factor)

    @property
    def api_weight(self) -> float:
        """DEM weight w of a simulated API: N (representative), else 1."""
        return float(self.factor) if self.method == "representative" else 1.0

    @property
    def carrier_sim_diameter(self) -> float:
        """Diameter (m) of a simulated carrier: N^(1/3) d for parcels, else d."""
        return self.carrier_diameter * self.carrier_primaries ** (1.0 / 3.0)

    @property
    def api_sim_diameter(self) -> float:
        """Diameter (m) of a simulated API: N^(1/3) d for parcels, else d."""
        s = float(self.factor) ** (1.0 / 3.0) if self.method == "parcel" else 1.0
        return self.api_diameter * s

    def with_method(self, method: str, factor: float = 1) -> DoseSpec:
        """The same dose simulated by another method / coarsening factor."""
        return dataclasses.replace(self, method=method, factor=factor)

    def counts(self) -> dict:
        """Summary dict: primaries and simulated entities."""
        return {
            "method": self.method,
            "factor": float(self.factor),
            "carriers_primary": self.n_carriers_primary,
            "api_per_carrier": self.n_api_per_carrier,
            "api_primary": self.n_api_primary,
            "carrier_entities": self.carrier_entities,
            "api_entities": self.api_entities,
            "api_weight": self.api_weight,
            "carrier_sim_diameter": self.carrier_sim_diameter,
            "api_sim_diameter": self.api_sim_diameter,
        }


# Coarsening factors of the paper's tables (Table 4: 5 um API; Table 5: 2 um API).
# 18.57 is printed for 130/7 (7 representative API per carrier).
PAPER_FACTORS = {
    5e-6: {"parcel": (1, 8, 15.625, 27), "representative": (1, 10, 130 / 7, 26)},
    2e-6: {"parcel": (1, 100, 200, 400), "representative": (1, 100, 200, 400)},
}


def paper_table(api_diameter=5e-6, dose_mg=3.5, mass_fraction=0.045, paper_rounding=True):
    """Entity counts of paper Table 4 (5 um API) or Table 5 (2 um API).

    Args:
        api_diameter: 5e-6 (Table 4) or 2e-6 (Table 5) m.
        dose_mg: carrier mass (mg). mass_fraction: API mass fraction.
        paper_rounding: round the carrier count and API per carrier to two significant
            figures first, as the paper's entries imply (see the module docstring).

    Returns:
        list of dicts, one per table row: 'parcel_factor', 'carrier_parcels',
        'api_parcels', 'rep_factor', 'carriers', 'rep_api'.
    """
    if api_diameter not in PAPER_FACTORS:
        raise ValueError(f"api_diameter must be 5e-6 or 2e-6 m (Tables 4, 5), got {api_diameter}")
    base = DoseSpec(dose_mg=dose_mg, api_diameter=api_diameter, mass_fraction=mass_fraction)
    if paper_rounding:
        base = dataclasses.replace(
            base,
            dose_mg=None,
            n_carriers=int(round_sig(base.n_carriers_primary)),
            api_per_carrier=int(round_sig(base.n_api_per_carrier)),
        )
    rows = []
    factors = PAPER_FACTORS[api_diameter]
    for fp, fr in zip(factors["parcel"], factors["representative"], strict=True):
        par = base.with_method("full" if fp == 1 else "parcel", fp)
        rep = base.with_method("full" if fr == 1 else "representative", fr)
        rows.append(
            {
                "parcel_factor": fp,
                "carrier_parcels": par.carrier_entities,
                "api_parcels": par.api_entities,
                "rep_factor": fr,
                "carriers": rep.carrier_entities,
                "rep_api": rep.api_entities,
            }
        )
    return rows
