"""Agglomerates from given API positions (array or file), skipping formation.

:func:`agglomerate_from_positions` (positions in, :class:`~.formation.Formed` out),
:func:`read_positions` (XYZ or plain-text tables) and :func:`write_xyz`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxdpi import materials as mat
from jaxdpi.scenarios.agglomerate.formation import Formed, contact_stats
from jaxdpi.scenarios.agglomerate.spec import AgglomerateSpec, agglomerate_particles


def agglomerate_from_positions(
    spec: AgglomerateSpec, api_positions, carrier_centre=(0.0, 0.0, 0.0)
) -> Formed:
    """Agglomerates from given API positions, skipping formation.

    Args:
        spec: AgglomerateSpec (``n_sim`` must match the count given).
        api_positions: (n_sim, 3) or (B, n_sim, 3) API centres (m), absolute, with the
            carrier at ``carrier_centre`` (m).

    Returns:
        :class:`Formed` with positions relative to the carrier (seeds -1).
    """
    pos = np.asarray(api_positions, float)
    if pos.ndim == 2:
        pos = pos[None]
    if pos.ndim != 3 or pos.shape[1:] != (spec.n_sim, 3):
        raise ValueError(
            f"api_positions must have shape (B, {spec.n_sim}, 3) or ({spec.n_sim}, 3), got {np.shape(api_positions)}"
        )
    if not np.all(np.isfinite(pos)):
        raise ValueError("api_positions must be finite")
    pos = pos - np.asarray(carrier_centre, float)
    p0 = agglomerate_particles(spec, pos[0])
    radius, species = np.asarray(p0.radius), np.asarray(p0.species)
    stats = [contact_stats(np.vstack([np.zeros((1, 3)), q]), radius, species) for q in pos]
    out = {key: np.array([s[key] for s in stats]) for key in stats[0]}
    return Formed(pos, np.full(pos.shape[0], -1), out)


def read_positions(path, units="m"):
    """Read particle positions from an XYZ file or a plain-text table.

    Formats:
        ``.xyz``: first line the count, second a comment, then ``name x y z`` lines; a
        name starting with 'C' (or 'carrier') is the carrier, anything else an API.
        other (plain text, '#' comments): rows ``x y z`` (all API) or ``x y z species``
        (0 carrier, 1 API).

    Args:
        path: file path. units: 'm' or 'um' (micrometres).

    Returns:
        (carrier_centres (Nc, 3), api_positions (Na, 3)) in metres.
    """
    path = Path(path)
    scale = {"m": 1.0, "um": 1e-6}.get(units)
    if scale is None:
        raise ValueError(f"units must be 'm' or 'um', got {units!r}")
    lines = path.read_text().splitlines()
    if path.suffix.lower() == ".xyz":
        count = int(lines[0].split()[0])
        rows = [ln.split() for ln in lines[2 : 2 + count]]
        if len(rows) != count:
            raise ValueError(f"{path}: header says {count} atoms, found {len(rows)} lines")
        names = [r[0] for r in rows]
        xyz = np.array([[float(v) for v in r[1:4]] for r in rows])
        is_carrier = np.array([n.lower().startswith("c") for n in names])
    else:
        data = np.loadtxt(path, comments="#", ndmin=2)
        if data.shape[1] not in (3, 4):
            raise ValueError(
                f"{path}: expected 3 or 4 columns (x y z [species]), got {data.shape[1]}"
            )
        xyz = data[:, :3]
        is_carrier = data[:, 3] == mat.CARRIER if data.shape[1] == 4 else np.zeros(len(data), bool)
    xyz = xyz * scale
    return xyz[is_carrier], xyz[~is_carrier]


def write_xyz(path, x, species, comment="jaxdpi agglomerate (m)"):
    """Write positions (N,3) (m) and species (N,) as an XYZ file (C = carrier, A = API)."""
    x = np.asarray(x, float)
    species = np.asarray(species)
    lines = [str(len(x)), comment]
    lines += [
        f"{'C' if s == mat.CARRIER else 'A'} {p[0]:.12e} {p[1]:.12e} {p[2]:.12e}"
        for s, p in zip(species, x, strict=True)
    ]
    Path(path).write_text("\n".join(lines) + "\n")
