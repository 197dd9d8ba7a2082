"""Restart files for long gas runs (``jaxdpi gas --resume``).

One HDF5 file holds the whole :class:`~jaxdpi.cfd._step.GasState` (face
velocities, pressure, ε, ν_t, the dynamic coefficient C², the step count and
the Adams–Bashforth tendency), so a resumed run continues bit for bit where
the interrupted one stopped, plus the run's settings (JSON) and its
bookkeeping (chunks done, snapshots written, timing). Written to a temporary
name and renamed, so an interruption during the write leaves the previous
checkpoint intact.

Layout: group ``state`` with one dataset per array field (tuple fields as
``name/0``, ``name/1``, …, stored in solver order (nx, ny, nz)); attributes
``settings`` and ``progress`` (JSON strings) and ``format`` (= 1).
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile

import h5py
import jax.numpy as jnp
import numpy as np

from jaxdpi.cfd._step import GasState

FORMAT = 1


def save(path, state: GasState, *, settings: dict, progress: dict) -> None:
    """Atomically write ``state`` with the run's ``settings`` and ``progress``."""
    path = os.fspath(path)
    fd, tmp = tempfile.mkstemp(suffix=".h5.tmp", dir=os.path.dirname(os.path.abspath(path)))
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["settings"] = json.dumps(settings, sort_keys=True)
            f.attrs["progress"] = json.dumps(progress, sort_keys=True)
            group = f.create_group("state")
            for field in dataclasses.fields(state):
                value = getattr(state, field.name)
                if isinstance(value, tuple):
                    sub = group.create_group(field.name)
                    for i, v in enumerate(value):
                        sub.create_dataset(str(i), data=np.asarray(v))
                else:
                    group.create_dataset(field.name, data=np.asarray(value))
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def load(path) -> tuple[GasState, dict, dict]:
    """Read a checkpoint back: ``(state, settings, progress)``.

    Raises ValueError if the file is not a gas checkpoint of this format.
    """
    with h5py.File(path, "r") as f:
        if int(f.attrs.get("format", -1)) != FORMAT or "state" not in f:
            raise ValueError(f"{path} is not a jaxdpi gas checkpoint (format {FORMAT})")
        settings = json.loads(f.attrs["settings"])
        progress = json.loads(f.attrs["progress"])
        group = f["state"]
        values = {}
        for field in dataclasses.fields(GasState):
            item = group[field.name]
            if isinstance(item, h5py.Group):
                values[field.name] = tuple(jnp.asarray(item[str(i)][...]) for i in range(len(item)))
            else:
                values[field.name] = jnp.asarray(item[...])
    return GasState(**values), settings, progress


def settings_mismatch(saved: dict, wanted: dict) -> list[str]:
    """Names of the settings that differ between a checkpoint and a new request."""
    keys = sorted(set(saved) | set(wanted))
    return [k for k in keys if saved.get(k) != wanted.get(k)]
