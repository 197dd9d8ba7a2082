"""HDF5 results of microscale sweeps (h5py), written atomically and resumable.

Schema ``jaxdpi.microscale/1`` (one file, ``results.h5``)::

    /                      attrs: schema, jaxdpi_version, created (UTC ISO), config_toml
                           (the full configuration as TOML text), config_hash (sha256)
    /params/<name>         dataset: every DEMParams field (SI units)
    /points/<point>/       one group per finished sweep point, <point> =
                           "<target>_<angle>_N<factor>_<method>", attrs: target,
                           angle_deg, factor, method, n_sim, wall_time_s, finished=1 and
                           every ImpactSpec field (prefix impact_)
        seed        (S,)        int    formation seeds (-1: given positions)
        speed       (V,)        m/s    normal impact speeds
        df, fpf     (S, V)      -      dispersion / fine particle fraction (primaries)
        size_fraction (S, V, K) -      fraction of API released in clusters of k=1..K API
        n_clusters  (S, V)      int
        settled     (S, V)      bool   stopping rule met (else max_time reached)
        t_settled, t_end (S, V) s
        steps       (S, V)      int
        api_positions (S, n_sim, 3) m  API relative to the carrier (agglomerate A)
        api_positions_b (S, n_sim, 3) m  agglomerate B (pair tests only)
        frames/x    (S*V, N, 3) m      optional final particle positions (seed-major)
        frames/radius, frames/species (N,)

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
import numpy as np

from jaxdpi.io.atomic import atomic_h5, refuse_other_run

SCHEMA = "jaxdpi.microscale/1"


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
        from jaxdpi import __version__

        f.attrs["schema"] = SCHEMA
        f.attrs["jaxdpi_version"] = __version__
        f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        f.attrs["config_toml"] = self.config_toml
        f.attrs["config_hash"] = self.hash
        g = f.create_group("params")
        if params is not None:
            for name in type(params).__dataclass_fields__:
                g.create_dataset(name, data=np.asarray(getattr(params, name)))
        f.create_group("points")

    def write_point(self, name: str, data: dict, attrs: dict, frames: dict | None = None):
        """Add (or replace) one finished point atomically.

        Args:
            name: point name. data: name -> array (see the schema). attrs: scalars.
            frames: optional {'x': (F, N, 3), 'radius': (N,), 'species': (N,)}.
        """

        def write(f):
            pts = f.require_group("points")
            if name in pts:
                del pts[name]
            g = pts.create_group(name)
            for key, value in data.items():
                g.create_dataset(key, data=np.asarray(value))
            for key, value in attrs.items():
                g.attrs[key] = value
            if frames is not None:
                fr = g.create_group("frames")
                for key, value in frames.items():
                    fr.create_dataset(key, data=np.asarray(value))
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
