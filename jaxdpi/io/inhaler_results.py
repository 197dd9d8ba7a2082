"""HDF5 results of an inhaler run (``OUT/inhaler.h5``), rewritten atomically at every output.

Schema (every dataset has a ``units`` attribute, "1" for dimensionless values, counts and
flags, and an ``axes`` attribute naming its dimensions; :mod:`jaxdpi.io.describe`):

* root attributes: ``config_toml`` (the whole resolved configuration), ``jaxdpi_version``,
  ``jax_version``, ``device`` ("<platform>/<kind>", :func:`jaxdpi.io.describe.provenance`),
  ``time`` (s, simulated time of this write), ``finished``.
* ``/particles``: per particle (axis ``particle``): ``pid``, ``species`` (0 carrier,
  1 API), ``radius`` (m, simulated sphere), ``primaries`` (primary particles each stands
  for), ``agglomerate`` (id of the agglomerate it started in).
* ``/exits``: per particle: ``exit_time`` (s; inf: still inside), ``exit_position`` (m,
  (particle, xyz)), ``exit_detached`` (API whose cluster held no carrier at exit),
  ``exit_fine`` (in a fine cluster, volume-equivalent diameter ≤ cut-off),
  ``exit_members`` (simulated API in its cluster at exit), ``detach_time`` (s, first
  detachment; inf: never), ``detach_x`` (m, axial position then; NaN: never).
* ``/timeseries``: per output (axis ``output``): ``time`` (s), ``inlet_speed`` (m/s),
  ``carriers_inside`` (fraction of carrier primaries), ``api_exited``, ``df_exit``,
  ``fpf_exit``, ``df_dose``, ``fpf_dose``, ``df_inside``, ``api_on_walls`` (fractions of
  API primaries; units "1", the fraction named by a ``meaning`` attribute), ``dp`` (Pa,
  inlet − outlet), ``courant`` (1), ``gas_dt_over_stable`` (1: Δt over the gas
  scheme's stable step at the measured peak velocity; above 1 past the solver's limit),
  ``max_gas_speed`` (m/s).
* ``/frames``: particle frames for ParaView (``inhaler_particles.xdmf``): ``x`` (m,
  (frame, particle, xyz)), ``time`` (s, (frame,)), ``radius``, ``species``.
* ``/summary``: attributes of :func:`jaxdpi.scenarios.inhaler.exit_summary` at this write.
"""

from __future__ import annotations

import h5py
import numpy as np

from jaxdpi.io.atomic import atomic_h5
from jaxdpi.io.describe import dataset as _dataset

PARTICLE_FIELDS = {
    "pid": ("1", "particle"),
    "species": ("1", "particle"),
    "radius": ("m", "particle"),
    "primaries": ("1", "particle"),
    "agglomerate": ("1", "particle"),
}
EXIT_FIELDS = {
    "exit_time": ("s", "particle"),
    "exit_position": ("m", "particle,xyz"),
    "exit_detached": ("1", "particle"),
    "exit_fine": ("1", "particle"),
    "exit_members": ("1", "particle"),
    "detach_time": ("s", "particle"),
    "detach_x": ("m", "particle"),
}
SERIES_UNITS = {
    "time": "s",
    "inlet_speed": "m/s",
    "dp": "Pa",
    "courant": "1",
    "gas_dt_over_stable": "1",
    "max_gas_speed": "m/s",
}
SERIES_MEANING = {"carriers_inside": "fraction of carrier primaries"}


def write_results(
    path, *, attrs: dict, particles: dict, exits: dict, series: dict, frames: dict, summary: dict
):
    """Write the whole results file to a temporary name and rename it (atomic)."""

    def write(f):
        for k, v in attrs.items():
            f.attrs[k] = v
        g = f.create_group("particles")
        for k, (u, a) in PARTICLE_FIELDS.items():
            _dataset(g, k, particles[k], u, a)
        g = f.create_group("exits")
        for k, (u, a) in EXIT_FIELDS.items():
            _dataset(g, k, exits[k], u, a)
        g = f.create_group("timeseries")
        for k, v in series.items():
            d = _dataset(g, k, v, SERIES_UNITS.get(k, "1"), "output")
            if k not in SERIES_UNITS:
                d.attrs["meaning"] = SERIES_MEANING.get(k, "fraction of API primaries")
        g = f.create_group("frames")
        _dataset(g, "x", frames["x"], "m", "frame,particle,xyz")
        _dataset(g, "time", frames["time"], "s", "frame")
        _dataset(g, "radius", particles["radius"], "m", "particle")
        _dataset(g, "species", np.asarray(particles["species"], np.int32), "1", "particle")
        g = f.create_group("summary")
        for k, v in summary.items():
            g.attrs[k] = v

    atomic_h5(path, write, copy=False)


def read_results(path) -> dict:
    """The results file as nested dicts of numpy arrays (plus ``attrs`` and ``summary``)."""
    out = {}
    with h5py.File(path, "r") as f:
        out["attrs"] = {k: f.attrs[k] for k in f.attrs}
        for name in ("particles", "exits", "timeseries", "frames"):
            out[name] = {k: f[name][k][...] for k in f[name]}
        out["summary"] = {k: f["summary"].attrs[k] for k in f["summary"].attrs}
    return out
