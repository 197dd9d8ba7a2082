"""HDF5 results of parameter sweeps (:mod:`jaxdpi.sweep`), atomic and resumable.

Schema ``jaxdpi.sweep/1`` (one file, ``sweep.h5``)::

    /                 attrs: schema, problem, jaxdpi_version, jax_version, devices (the
                      device kinds the batch was sharded over), created (UTC ISO),
                      config_toml (the whole resolved configuration), config_hash,
                      swept (JSON list of the axes that vary)
    /axes/<axis>      the values the axis takes over the sweep (sorted unique), attrs
                      units, help
    /points/<name>/   one group per finished point, name p00000, p00001, ... in the
                      order of :func:`jaxdpi.sweep.expand_points`; attrs: every axis
                      value (SI units as in /axes), label (list sweeps), finished = 1
        <field>       one dataset per :data:`jaxdpi.sweep.RESULT_FIELDS` entry (scalars;
                      size_fraction (K,)), attrs units, meaning

Every group of points is added in one atomic write (:func:`jaxdpi.io.atomic.atomic_h5`):
an interrupted sweep leaves the file as it was after the last finished group, and the
rerun skips the points it holds. A file of another configuration is refused.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
from pathlib import Path

import h5py
import numpy as np

from jaxdpi.io.atomic import atomic_h5, refuse_other_run

SCHEMA = "jaxdpi.sweep/1"


def config_hash(config_toml: str) -> str:
    return hashlib.sha256(config_toml.encode()).hexdigest()


class SweepFile:
    """The results file of one sweep configuration (TOML text) at ``path``."""

    def __init__(self, path, config_toml: str, problem: str, points=None, swept=()):
        import jax

        from jaxdpi import __version__
        from jaxdpi.sweep import AXES

        self.path = Path(path)
        self.hash = config_hash(config_toml)
        if refuse_other_run(self.path, SCHEMA, self.hash, "sweep configuration"):
            return

        def header(f):
            f.attrs["schema"] = SCHEMA
            f.attrs["problem"] = problem
            f.attrs["jaxdpi_version"] = __version__
            f.attrs["jax_version"] = jax.__version__
            f.attrs["devices"] = json.dumps(sorted({d.device_kind for d in jax.devices()}))
            f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            f.attrs["config_toml"] = config_toml
            f.attrs["config_hash"] = self.hash
            f.attrs["swept"] = json.dumps(list(swept))
            g = f.create_group("axes")
            for name, axis in AXES.items():
                if points and name in points[0]:
                    d = g.create_dataset(name, data=np.unique([p[name] for p in points]))
                    d.attrs["units"] = axis.unit
                    d.attrs["help"] = axis.help
            f.create_group("points")

        atomic_h5(self.path, header, copy=False)

    def finished(self) -> set:
        """Names of the points already written."""
        with h5py.File(self.path, "r") as f:
            return {k for k, g in f["points"].items() if g.attrs.get("finished", 0) == 1}

    def write_points(self, names, points, results) -> None:
        """Add finished points (one atomic write for all of them)."""
        from jaxdpi.sweep import RESULT_FIELDS

        def write(f):
            pts = f["points"]
            for name, point, result in zip(names, points, results, strict=True):
                if name in pts:
                    del pts[name]
                g = pts.create_group(name)
                for k, v in point.items():
                    g.attrs[k] = v
                for k, v in result.items():
                    d = g.create_dataset(k, data=np.asarray(v))
                    unit, meaning = RESULT_FIELDS.get(k, ("", ""))
                    d.attrs["units"] = unit
                    d.attrs["meaning"] = meaning
                g.attrs["finished"] = 1

        atomic_h5(self.path, write)


def read_sweep(path) -> dict:
    """{'points': [axis dicts], 'results': [field dicts], 'names': [...], 'attrs': {...}}
    for the finished points of a sweep file, in point-name order."""
    out = {"points": [], "results": [], "names": []}
    with h5py.File(path, "r") as f:
        if f.attrs.get("schema") != SCHEMA:
            raise ValueError(f"{path} is not a {SCHEMA} file")
        out["attrs"] = {k: f.attrs[k] for k in f.attrs}
        for name in sorted(f["points"]):
            g = f["points"][name]
            if g.attrs.get("finished", 0) != 1:
                continue
            out["names"].append(name)
            out["points"].append(
                {
                    k: (v.item() if hasattr(v, "item") else v)
                    for k, v in g.attrs.items()
                    if k != "finished"
                }
            )
            out["results"].append({k: g[k][()] for k in g})
    out["swept"] = json.loads(out["attrs"].get("swept", "[]"))
    return out
