"""HDF5 snapshots of cell-centred gas fields (velocity, pressure, ν_t, ε).

Layout of one file: datasets stored z-slowest / x-fastest, ``(nz, ny, nx)`` for scalars
and ``(nz, ny, nx, 3)`` for vectors (components u_x, u_y, u_z), the order ParaView's
XDMF reader expects. Every dataset has a ``units`` attribute and an ``axes`` attribute
naming its dimensions in that stored order (``"z,y,x"``, ``"z,y,x,xyz"``; see
:mod:`jaxdpi.io.describe`). Root attributes: ``time`` [s], ``spacing`` [m], ``origin``
[m] (x, y, z), ``shape`` (nx, ny, nz): the grid in x, y, z order, i.e. the reverse of
the stored spatial axes (``shape_axes`` = "x,y,z" says so); ``attr_units`` (JSON: the
unit of each of these attributes); the provenance (``jaxdpi_version``, ``jax_version``,
``device``) and, where the writer is given it, ``config_toml``: the run's resolved
settings. Files are written to a temporary name in the same directory and renamed, so a
reader never sees a partial snapshot. :func:`read_snapshot` returns the fields in
(nx, ny, nz[, 3]) order again.
"""

from __future__ import annotations

import json

import h5py
import numpy as np

from jaxdpi.io.atomic import atomic_h5
from jaxdpi.io.describe import dataset, provenance

# Units of the fields the gas writers store (cell_fields of jaxdpi.cfd._diagnostics):
# p is the gauge pressure [Pa]; eps the gas volume fraction; solid the solid indicator.
FIELD_UNITS = {
    "velocity": "m/s",
    "pressure": "Pa",
    "nu_t": "m^2/s",
    "eps": "1",
    "solid": "1",
}
ATTR_UNITS = {"time": "s", "spacing": "m", "origin": "m", "shape": "1"}


def to_file_order(a):
    """(nx, ny, nz[, 3]) array → (nz, ny, nx[, 3]) as stored."""
    a = np.asarray(a)
    return np.swapaxes(a, 0, 2)


def write_snapshot(
    path,
    fields: dict,
    *,
    time: float,
    spacing: float,
    origin,
    shape,
    config_toml: str | None = None,
    units: dict | None = None,
) -> None:
    """Atomically write ``fields`` (name → (nx, ny, nz) or (nx, ny, nz, 3) array).

    Args:
        path: the ``.h5`` file. fields: name → array in (nx, ny, nz[, 3]) order.
        time: simulated time [s]. spacing: cell size [m]. origin: (3,) [m].
        shape: (nx, ny, nz). config_toml: optional resolved run settings (TOML text),
            stored as the ``config_toml`` attribute. units: name → unit for fields not in
            :data:`FIELD_UNITS`.
    Raises:
        ValueError for a field without units or whose grid is not ``shape``.
    """
    known = {**FIELD_UNITS, **(units or {})}
    shape = tuple(int(n) for n in shape)
    for name, value in fields.items():
        if name not in known:
            raise ValueError(f"gas field {name!r} has no units: pass units={{{name!r}: ...}}")
        if np.shape(value)[:3] != shape:
            raise ValueError(f"gas field {name!r}: shape {np.shape(value)} is not {shape}[, 3]")

    def write(f):
        f.attrs["time"] = float(time)
        f.attrs["spacing"] = float(spacing)
        f.attrs["origin"] = np.asarray(origin, dtype=float)
        f.attrs["shape"] = np.asarray(shape, dtype=int)
        f.attrs["shape_axes"] = "x,y,z"
        f.attrs["attr_units"] = json.dumps(ATTR_UNITS)
        for key, value in provenance().items():
            f.attrs[key] = value
        if config_toml is not None:
            f.attrs["config_toml"] = config_toml
        for name, value in fields.items():
            stored = to_file_order(value)
            axes = ["z", "y", "x"] + ["xyz"] * (stored.ndim - 3)
            dataset(f, name, stored, known[name], axes, compression="gzip")

    atomic_h5(path, write, copy=False)


def read_snapshot(path) -> dict:
    """Read a snapshot back: fields in (nx, ny, nz[, 3]) order plus ``attrs``."""
    out = {}
    with h5py.File(path, "r") as f:
        for name in f:
            out[name] = np.swapaxes(f[name][...], 0, 2)
        out["attrs"] = {k: f.attrs[k] for k in f.attrs}
    return out
