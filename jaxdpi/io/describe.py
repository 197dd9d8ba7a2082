"""Self-describing HDF5: datasets with ``units`` and ``axes``, files with their provenance.

Every dataset a results writer makes goes through :func:`dataset`, which stores two
string attributes beside the data:

* ``units``: the SI unit ("m", "m/s", "Pa", "m^2/s", "s", "J", ...; "1" for counts,
  flags, indices and other dimensionless values);
* ``axes``: one comma-separated name per dimension, slowest first (``"frame,particle,xyz"``;
  "" for a scalar), checked against the array's rank so a file cannot name fewer or more
  dimensions than it stores.

:func:`provenance` is the set of file attributes that say what wrote the file: the
jaxdpi and JAX versions and the device JAX ran on.
"""

from __future__ import annotations

import numpy as np


def axes_names(axes) -> list[str]:
    """The dimension names of an ``axes`` attribute (string or sequence); "" names none."""
    if isinstance(axes, str):
        return [a.strip() for a in axes.split(",")] if axes.strip() else []
    return [str(a) for a in axes]


def dataset(group, name: str, data, units: str, axes, **kwargs):
    """Create ``group[name]`` from ``data`` with ``units`` and ``axes`` attributes.

    Args:
        group: an open h5py File or Group. name: dataset name. data: array-like.
        units: unit string ("1" if dimensionless). axes: one name per dimension of
            ``data``, as a sequence or a comma-separated string (slowest first).
        kwargs: passed to ``create_dataset`` (``compression``, ...).
    Returns:
        the h5py Dataset.
    Raises:
        TypeError for data HDF5 cannot store (Python objects); ValueError if ``axes``
        does not name every dimension of ``data``.
    """
    data = np.asarray(data)
    if data.dtype == object:
        raise TypeError(f"dataset {name!r}: HDF5 cannot store Python objects")
    names = axes_names(axes)
    if len(names) != data.ndim:
        raise ValueError(
            f"dataset {name!r}: axes {names} name {len(names)} dimensions, data has shape "
            f"{data.shape}"
        )
    d = group.create_dataset(name, data=data, **kwargs)
    d.attrs["units"] = units
    d.attrs["axes"] = ",".join(names)
    return d


def provenance() -> dict:
    """File attributes naming what wrote a file.

    Returns:
        {'jaxdpi_version', 'jax_version', 'device'}: ``device`` is
        "<platform>/<device kind>" of ``jax.devices()[0]``, e.g. "cpu/cpu" or
        "gpu/NVIDIA H100 80GB HBM3".
    """
    import jax

    from jaxdpi import __version__

    d = jax.devices()[0]
    return {
        "jaxdpi_version": __version__,
        "jax_version": jax.__version__,
        "device": f"{d.platform}/{d.device_kind}",
    }
