"""HDF5 results of microscale sweeps (h5py), written atomically and resumable.

Schema ``jaxdpi.microscale/1`` (one file, ``results.h5``). Every dataset has a ``units``
attribute ("1": dimensionless or a count) and an ``axes`` attribute naming its
dimensions, slowest first (:mod:`jaxdpi.io.describe`)::

    /                      attrs: schema, jaxdpi_version, jax_version, device
                           ("<platform>/<kind>" of jax.devices()[0]), created (UTC ISO),
                           config_toml (the full configuration as TOML text),
                           config_hash (sha256)
    /params/<name>         dataset: every DEMParams field (SI units, :data:`PARAM_FIELDS`)
    /points/<point>/       one group per finished sweep point, <point> =
                           "<target>_<angle>_N<factor>_<method>", attrs: target,
                           angle_deg, factor, method, n_sim, wall_time_s, finished=1 and
                           every ImpactSpec field (prefix impact_)
        seed        (seed,)              1    formation seeds (-1: given positions)
        speed       (speed,)             m/s  normal impact speeds
        df, fpf     (seed, speed)        1    dispersion / fine particle fraction (primaries)
        size_fraction (seed, speed, cluster_size)  1  fraction of API released in
                                              clusters of k=1..K API
        n_clusters  (seed, speed)        1
        settled     (seed, speed)        1    bool: stopping rule met (else max_time)
        t_settled, t_end (seed, speed)   s
        steps       (seed, speed)        1
        api_positions (seed, api, xyz)   m    API relative to the carrier (agglomerate A)
        api_positions_b (seed, api, xyz) m    agglomerate B (pair tests only)
        frames/x    (frame, particle, xyz) m  optional final particle positions, one frame
                                              per run (S*V, seed-major)
        frames/time (frame,)             s    simulated time of each frame (the run's t_end)
        frames/radius (particle,) m, frames/species (particle,) 1

Atomic writes: every change is made on a temporary copy next to the file, then moved
over it with ``os.replace``; an interrupted run leaves either the old or the new file,
never a half-written one. Resume: :meth:`ResultsFile.finished` lists the finished
points; a sweep skips them. A file written with a different configuration is refused.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
import tempfile
from pathlib import Path

import h5py

from jaxdpi.io.atomic import atomic_h5, refuse_other_run
from jaxdpi.io.describe import dataset, provenance

SCHEMA = "jaxdpi.microscale/1"

# (units, axes) of every dataset a point may hold; a name not listed is refused, so no
# dataset reaches the file without its units.
POINT_FIELDS = {
    "seed": ("1", "seed"),
    "speed": ("m/s", "speed"),
    "df": ("1", "seed,speed"),
    "fpf": ("1", "seed,speed"),
    "size_fraction": ("1", "seed,speed,cluster_size"),
    "n_clusters": ("1", "seed,speed"),
    "settled": ("1", "seed,speed"),
    "t_settled": ("s", "seed,speed"),
    "t_end": ("s", "seed,speed"),
    "steps": ("1", "seed,speed"),
    "api_positions": ("m", "seed,api,xyz"),
    "api_positions_b": ("m", "seed,api,xyz"),
}
FRAME_FIELDS = {
    "x": ("m", "frame,particle,xyz"),
    "time": ("s", "frame"),
    "radius": ("m", "particle"),
    "species": ("1", "particle"),
}
# DEMParams fields (see jaxdpi.dem.DEMParams); per-species pairs have axis "species".
PARAM_FIELDS = {
    "young": ("Pa", "species"),
    "poisson": ("1", "species"),
    "young_wall": ("Pa", ""),
    "poisson_wall": ("1", ""),
    "restitution": ("1", ""),
    "restitution_wall": ("1", ""),
    "mu_s": ("1", ""),
    "mu_s_wall": ("1", ""),
    "mu_r": ("1", ""),
    "mu_r_wall": ("1", ""),
    "hamaker": ("J", ""),
    "hamaker_wall": ("J", ""),
    "s_min": ("m", ""),
    "gravity": ("m/s^2", "xyz"),
    "soft_theta": ("1", ""),
    "soft_shift": ("m", ""),
    "soft_gap": ("m", ""),
}


def _described(group, name, value, table, what):
    if name not in table:
        raise ValueError(
            f"{what} dataset {name!r} has no units: add it to jaxdpi.io.hdf5_results "
            f"(known: {', '.join(table)})"
        )
    units, axes = table[name]
    return dataset(group, name, value, units, axes)


def check_writable(folder) -> Path:
    """Create ``folder`` if needed and check a file can be written there.

    Raises:
        ValueError naming the output folder if it cannot be created or written.
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".probe-")
        os.close(fd)
        os.remove(probe)
    except OSError as exc:
        raise ValueError(
            f"output folder {str(folder)!r} cannot be written: {exc.strerror or exc}"
        ) from None
    return folder


def config_hash(config_toml: str) -> str:
    return hashlib.sha256(config_toml.encode()).hexdigest()


class ResultsFile:
    """A results file at ``path`` for one configuration (TOML text)."""

    def __init__(self, path, config_toml: str, params=None):
        self.path = Path(path)
        self.config_toml = config_toml
        self.hash = config_hash(config_toml)
        check_writable(self.path.parent)
        if not refuse_other_run(self.path, SCHEMA, self.hash):
            self._atomic(lambda f: self._write_header(f, params), copy=False)

    # ------------------------------------------------------------------ writing
    def _atomic(self, write, copy=True):
        atomic_h5(self.path, write, copy=copy)

    def _write_header(self, f, params):
        f.attrs["schema"] = SCHEMA
        for key, value in provenance().items():
            f.attrs[key] = value
        f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        f.attrs["config_toml"] = self.config_toml
        f.attrs["config_hash"] = self.hash
        g = f.create_group("params")
        if params is not None:
            for name in type(params).__dataclass_fields__:
                _described(g, name, getattr(params, name), PARAM_FIELDS, "params")
        f.create_group("points")

    def write_point(self, name: str, data: dict, attrs: dict, frames: dict | None = None):
        """Add (or replace) one finished point atomically.

        Args:
            name: point name. data: name -> array (see the schema; names in
                :data:`POINT_FIELDS`). attrs: scalars.
            frames: optional {'x': (F, N, 3) m, 'time': (F,) s, 'radius': (N,) m,
                'species': (N,)}.
        Raises:
            ValueError for a dataset name without units (nothing is written).
        """

        def write(f):
            pts = f.require_group("points")
            if name in pts:
                del pts[name]
            g = pts.create_group(name)
            for key, value in data.items():
                _described(g, key, value, POINT_FIELDS, "point")
            for key, value in attrs.items():
                g.attrs[key] = value
            if frames is not None:
                fr = g.create_group("frames")
                for key, value in frames.items():
                    _described(fr, key, value, FRAME_FIELDS, "frames")
            g.attrs["finished"] = 1

        self._atomic(write)

    # ------------------------------------------------------------------ reading
    def finished(self) -> set:
        """Names of the points already written."""
        if not self.path.exists():
            return set()
        with h5py.File(self.path, "r") as f:
            return {k for k, g in f["points"].items() if g.attrs.get("finished", 0) == 1}


def read_results(path) -> dict:
    """All points of a results file: {point: {dataset: array, 'attrs': dict}}."""
    out = {}
    with h5py.File(path, "r") as f:
        if f.attrs.get("schema") != SCHEMA:
            raise ValueError(f"{path} is not a {SCHEMA} file")
        for name, g in f["points"].items():
            d = {k: g[k][()] for k in g if isinstance(g[k], h5py.Dataset)}
            d["attrs"] = dict(g.attrs)
            out[name] = d
        out["_config_toml"] = f.attrs["config_toml"]
    return out
