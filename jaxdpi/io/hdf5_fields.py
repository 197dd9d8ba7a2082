"""HDF5 snapshots of cell-centred gas fields (velocity, pressure, ν_t, ε).

Layout of one file: datasets stored z-slowest / x-fastest, ``(nz, ny, nx)``
for scalars and ``(nz, ny, nx, 3)`` for vectors, the order ParaView's XDMF
reader expects; attributes ``time`` [s], ``spacing`` [m], ``origin`` [m]
(x, y, z) and ``shape`` (nx, ny, nz). Files are written to a temporary name in
the same directory and renamed, so a reader never sees a partial snapshot.
"""

from __future__ import annotations

import h5py
import numpy as np

from jaxdpi.io.atomic import atomic_h5


def to_file_order(a):
    """(nx, ny, nz[, 3]) array → (nz, ny, nx[, 3]) as stored."""
    a = np.asarray(a)
    return np.swapaxes(a, 0, 2)


def write_snapshot(path, fields: dict, *, time: float, spacing: float, origin, shape) -> None:
    """Atomically write ``fields`` (name → (nx, ny, nz) or (nx, ny, nz, 3) array)."""

    def write(f):
        f.attrs["time"] = float(time)
        f.attrs["spacing"] = float(spacing)
        f.attrs["origin"] = np.asarray(origin, dtype=float)
        f.attrs["shape"] = np.asarray(shape, dtype=int)
        for name, value in fields.items():
            f.create_dataset(name, data=to_file_order(value), compression="gzip")

    atomic_h5(path, write, copy=False)


def read_snapshot(path) -> dict:
    """Read a snapshot back: fields in (nx, ny, nz[, 3]) order plus ``attrs``."""
    out = {}
    with h5py.File(path, "r") as f:
        for name in f:
            out[name] = np.swapaxes(f[name][...], 0, 2)
        out["attrs"] = {k: f.attrs[k] for k in f.attrs}
    return out
