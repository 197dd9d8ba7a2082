"""Coarse-graining constructions: representative API and Discrete Parcel Method parcels.

Representative particle approach (Liu et al. 2021, docs/physics.md §4): all carriers
are kept; of n_api primary API only n_api / N are simulated, each with weight w = N.
The DEM then multiplies pair forces by max(w_i, w_j) and mass/inertia by w
(:mod:`jaxdpi.dem.interactions`), so nothing else changes here but the weights.

Discrete Parcel Method (the comparison method): N primaries become one sphere of
diameter N^(1/3) d (same density, hence the same total mass), colliding and cohering
as that bigger sphere; its weight stays 1 for the DEM. The gas force is computed per
primary diameter and multiplied by N; :class:`ParcelInfo` records N and the primary
radius for the coupling.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


def check_coarsening_factor(n_api: int, factor: int) -> int:
    """Validate a coarsening factor N for n_api primaries; returns the representative count."""
    if int(factor) != factor or factor < 1:
        raise ValueError(f"coarsening factor must be an integer >= 1, got {factor}")
    factor = int(factor)
    if n_api % factor:
        divisors = [d for d in range(1, n_api + 1) if n_api % d == 0]
        raise ValueError(
            f"coarsening factor {factor} does not divide the API count {n_api}; allowed: {divisors}"
        )
    return n_api // factor


def representative_subset(api_positions, factor: int, rng=None):
    """Pick n_api / N of the primary API positions to stand for all of them.

    Args:
        api_positions: (n_api, 3) positions (m) of the primary API (e.g. of a formed
            agglomerate).
        factor: coarsening factor N (must divide n_api).
        rng: numpy Generator for a random choice; None takes every N-th API.

    Returns:
        (positions (n_api/N, 3), weights (n_api/N,) all equal to N).
    """
    api_positions = np.asarray(api_positions, float)
    count = check_coarsening_factor(api_positions.shape[0], factor)
    if rng is None:
        chosen = np.arange(count) * factor
    else:
        chosen = np.sort(rng.choice(api_positions.shape[0], size=count, replace=False))
    return api_positions[chosen], np.full(count, float(factor))


def parcel_radius(primary_radius, n_per_parcel):
    """Radius (m) of a DPM parcel of n primaries: r n^(1/3)."""
    if n_per_parcel < 1:
        raise ValueError(f"n_per_parcel must be >= 1, got {n_per_parcel}")
    return primary_radius * float(n_per_parcel) ** (1.0 / 3.0)


class ParcelInfo(NamedTuple):
    """What the gas coupling needs to know about DPM parcels (per particle arrays)."""

    primaries_per_parcel: np.ndarray  # (N,) N
    primary_radius: np.ndarray  # (N,) m


def parcel_counts(n_primary: int, n_per_parcel: int) -> int:
    """Number of parcels for n_primary primaries (paper Tables 4-5: rounded to nearest)."""
    if n_per_parcel < 1:
        raise ValueError(f"n_per_parcel must be >= 1, got {n_per_parcel}")
    return max(1, int(round(n_primary / n_per_parcel)))


def parcel_system(radius, species, n_per_parcel_by_species):
    """Radii and parcel info for a DPM system.

    Args:
        radius: (N,) primary radius of each parcel's primaries (m).
        species: (N,) species codes.
        n_per_parcel_by_species: mapping species -> primaries per parcel.

    Returns:
        (parcel radii (N,), ParcelInfo).
    """
    radius = np.asarray(radius, float)
    species = np.asarray(species)
    counts = np.array([n_per_parcel_by_species.get(int(s), 1) for s in species], float)
    if np.any(counts < 1):
        raise ValueError("primaries per parcel must be >= 1")
    return radius * counts ** (1.0 / 3.0), ParcelInfo(counts, radius.copy())


def make_parcel_particles(x, primary_radius, density, species, n_per_parcel_by_species, v=None):
    """Particles of a Discrete Parcel Method system.

    Args:
        x: (N,3) parcel centres (m). primary_radius: (N,) or scalar primary radius (m).
        density: (N,) or scalar (kg/m^3). species: (N,) or scalar species codes.
        n_per_parcel_by_species: e.g. ``{0: 3, 1: 3}`` primaries per parcel.
        v: (N,3) velocities (m/s) or None.

    Returns:
        (Particles with radius r N^(1/3) and weight 1, ParcelInfo).
    """
    from jaxdpi.dem.particles import make_particles

    x = np.asarray(x, float)
    n = x.shape[0]
    radius = np.broadcast_to(np.asarray(primary_radius, float), (n,))
    species = np.broadcast_to(np.asarray(species), (n,))
    radii, info = parcel_system(radius, species, n_per_parcel_by_species)
    return make_particles(x, radii, density, species=species, v=v), info
