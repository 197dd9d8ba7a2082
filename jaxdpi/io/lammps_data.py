"""Reader for LAMMPS data files written for ``atom_style sphere`` (pure numpy).

Only what the GRANULAR benchmark anchors need is supported: the header
(``N atoms``, ``N atom types``, box bounds, optional tilt factors), the ``Atoms``
section in sphere layout and the optional ``Velocities`` section.  ``Masses`` is
accepted and ignored (sphere atoms carry their own density); any other section
is rejected, because a file with bonds or another atom style is not one this
reader understands.

Sphere layouts (from the LAMMPS ``read_data`` documentation)::

    Atoms       id type diameter density x y z [ix iy iz]
    Velocities  id vx vy vz wx wy wz

No unit conversion is done: the anchor files use ``units si``, so diameters are
in m, densities in kg/m^3, positions in m, velocities in m/s and angular
velocities in rad/s.  Note that LAMMPS reads the density column as a *mass* for
point particles (diameter 0); such files are returned as is.
"""

from __future__ import annotations

import os
import re

import numpy as np

__all__ = ["read_lammps_data"]

_HEADER_COUNT = re.compile(r"^(\d+)\s+(atoms|atom types)$")
_HEADER_BOUNDS = re.compile(r"^(\S+)\s+(\S+)\s+(xlo xhi|ylo yhi|zlo zhi)$")
_HEADER_TILT = re.compile(r"^(\S+)\s+(\S+)\s+(\S+)\s+xy xz yz$")
_HEADER_OTHER = re.compile(
    r"^\d+\s+(bonds|angles|dihedrals|impropers|ellipsoids|lines|triangles|bodies)$"
)
_ALLOWED_SECTIONS = {"Atoms", "Velocities", "Masses"}


def _strip(line: str) -> str:
    return line.split("#", 1)[0].strip()


def _is_number(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def read_lammps_data(path: str | os.PathLike) -> dict:
    """Parse a LAMMPS ``atom_style sphere`` data file.

    Returns a dict, with per-atom arrays sorted by atom id:

    - ``ids`` (N,) int64, ``types`` (N,) int64
    - ``diameter`` (N,) float64 [m], ``density`` (N,) float64 [kg/m^3]
    - ``positions`` (N, 3) [m]
    - ``velocities`` (N, 3) [m/s] (zeros when there is no Velocities section)
    - ``angular_velocities`` (N, 3) [rad/s], or ``None`` when there is no
      Velocities section; ``has_velocities`` says which
    - ``image`` (N, 3) int64 image flags (zeros when the file has none)
    - ``box`` (3, 2) float64: rows x, y, z; columns lo, hi [m]
    - ``tilt`` (3,) xy xz yz, or ``None`` for an orthogonal box
    - ``n_atom_types`` int, ``title`` str (the first line)

    Raises ``ValueError`` naming the file and line for malformed input.
    """
    path = os.fspath(path)
    with open(path, encoding="utf-8") as fh:
        lines = fh.read().splitlines()
    if not lines:
        raise ValueError(f"{path}: empty file (expected a LAMMPS data file)")

    def err(lineno: int, msg: str) -> ValueError:
        text = lines[lineno - 1].strip() if 0 < lineno <= len(lines) else ""
        return ValueError(f"{path}:{lineno}: {msg}: {text!r}")

    title = lines[0].strip()
    natoms = ntypes = None
    box = np.full((3, 2), np.nan)
    tilt = None
    axis = {"xlo xhi": 0, "ylo yhi": 1, "zlo zhi": 2}

    # ---- header: everything up to the first section keyword --------------------
    i = 1
    while i < len(lines):
        s = _strip(lines[i])
        if not s:
            i += 1
            continue
        if not _is_number(s.split()[0]):
            break  # a section keyword
        s = " ".join(s.split())
        if m := _HEADER_COUNT.match(s):
            if m.group(2) == "atoms":
                natoms = int(m.group(1))
            else:
                ntypes = int(m.group(1))
        elif m := _HEADER_BOUNDS.match(s):
            try:
                lo, hi = float(m.group(1)), float(m.group(2))
            except ValueError:
                raise err(i + 1, "bad box bounds") from None
            if not hi > lo:
                raise err(i + 1, "box hi must exceed lo")
            box[axis[m.group(3)]] = lo, hi
        elif m := _HEADER_TILT.match(s):
            try:
                tilt = np.array([float(m.group(k)) for k in (1, 2, 3)])
            except ValueError:
                raise err(i + 1, "bad tilt factors") from None
        elif _HEADER_OTHER.match(s):
            if int(s.split()[0]) != 0:
                raise err(i + 1, "unsupported header entry for atom_style sphere")
        elif re.match(r"^\d+\s+\w+ types$", s) or re.match(r"^\d+\s+extra \w+ per atom$", s):
            pass  # counts of bond/angle/... types: irrelevant for sphere
        else:
            raise err(i + 1, "unrecognised header line")
        i += 1

    if natoms is None:
        raise ValueError(f"{path}: header has no 'N atoms' line")
    if ntypes is None:
        raise ValueError(f"{path}: header has no 'N atom types' line")
    if np.isnan(box).any():
        raise ValueError(f"{path}: header lacks one of the xlo xhi / ylo yhi / zlo zhi lines")

    # ---- sections -------------------------------------------------------------
    sections: dict[str, list[tuple[int, list[str]]]] = {}
    current = None
    while i < len(lines):
        raw = lines[i]
        s = _strip(raw)
        if s:
            toks = s.split()
            if not _is_number(toks[0]):
                name = s
                if name not in _ALLOWED_SECTIONS:
                    raise err(
                        i + 1,
                        "unsupported section (this reader handles atom_style sphere: "
                        "Atoms, Velocities, Masses)",
                    )
                if name in sections:
                    raise err(i + 1, f"duplicate {name} section")
                if name == "Atoms" and "#" in raw:
                    hint = raw.split("#", 1)[1].strip()
                    if hint and hint != "sphere":
                        raise err(i + 1, f"atom style hint is {hint!r}, expected 'sphere'")
                sections[name] = []
                current = name
            else:
                if current is None:  # cannot happen: header loop stops at a keyword
                    raise err(i + 1, "data line outside a section")
                sections[current].append((i + 1, toks))
        i += 1

    if "Atoms" not in sections:
        raise ValueError(f"{path}: no Atoms section")
    rows = sections["Atoms"]
    if len(rows) != natoms:
        ln = rows[-1][0] if rows else len(lines)
        raise err(ln, f"Atoms section has {len(rows)} lines but the header says {natoms} atoms")

    ids = np.empty(natoms, dtype=np.int64)
    types = np.empty(natoms, dtype=np.int64)
    real = np.empty((natoms, 5))  # diameter density x y z
    image = np.zeros((natoms, 3), dtype=np.int64)
    for k, (ln, toks) in enumerate(rows):
        if len(toks) not in (7, 10):
            raise err(
                ln,
                f"Atoms line has {len(toks)} columns; sphere needs "
                "'id type diameter density x y z [ix iy iz]' (7 or 10)",
            )
        try:
            ids[k] = int(toks[0])
            types[k] = int(toks[1])
            real[k] = [float(t) for t in toks[2:7]]
            if len(toks) == 10:
                image[k] = [int(t) for t in toks[7:10]]
        except ValueError:
            raise err(ln, "cannot parse Atoms line") from None
        if ids[k] < 1:
            raise err(ln, "atom id must be positive")
        if not 1 <= types[k] <= ntypes:
            raise err(ln, f"atom type {types[k]} outside 1..{ntypes}")
        if real[k, 0] < 0 or real[k, 1] <= 0:
            raise err(ln, "diameter must be >= 0 and density > 0")
    if not np.isfinite(real).all():
        bad = rows[int(np.flatnonzero(~np.isfinite(real).all(axis=1))[0])][0]
        raise err(bad, "non-finite value in Atoms line")
    uniq, counts = np.unique(ids, return_counts=True)
    if (counts > 1).any():
        dup = uniq[counts > 1][0]
        raise err(rows[int(np.flatnonzero(ids == dup)[1])][0], f"duplicate atom id {dup}")

    order = np.argsort(ids, kind="stable")
    out = {
        "title": title,
        "ids": ids[order],
        "types": types[order],
        "diameter": real[order, 0].copy(),
        "density": real[order, 1].copy(),
        "positions": real[order, 2:5].copy(),
        "image": image[order],
        "box": box,
        "tilt": tilt,
        "n_atom_types": int(ntypes),
    }

    vel = np.zeros((natoms, 3))
    omega = None
    if "Velocities" in sections:
        vrows = sections["Velocities"]
        if len(vrows) != natoms:
            ln = vrows[-1][0] if vrows else len(lines)
            raise err(ln, f"Velocities section has {len(vrows)} lines but there are {natoms} atoms")
        vids = np.empty(natoms, dtype=np.int64)
        vv = np.empty((natoms, 6))
        for k, (ln, toks) in enumerate(vrows):
            if len(toks) != 7:
                raise err(
                    ln,
                    f"Velocities line has {len(toks)} columns; sphere needs "
                    "'id vx vy vz wx wy wz' (7)",
                )
            try:
                vids[k] = int(toks[0])
                vv[k] = [float(t) for t in toks[1:7]]
            except ValueError:
                raise err(ln, "cannot parse Velocities line") from None
        if not np.isfinite(vv).all():
            bad = vrows[int(np.flatnonzero(~np.isfinite(vv).all(axis=1))[0])][0]
            raise err(bad, "non-finite value in Velocities line")
        vorder = np.argsort(vids, kind="stable")
        if not np.array_equal(vids[vorder], out["ids"]):
            missing = np.setdiff1d(out["ids"], vids)
            extra = np.setdiff1d(vids, out["ids"])
            if extra.size:
                ln = vrows[int(np.flatnonzero(vids == extra[0])[0])][0]
                raise err(ln, f"Velocities line for unknown atom id {extra[0]}")
            raise ValueError(
                f"{path}: Velocities section lacks atom id {missing[0]} (or repeats another id)"
            )
        vel = vv[vorder, 0:3].copy()
        omega = vv[vorder, 3:6].copy()

    out["velocities"] = vel
    out["angular_velocities"] = omega
    out["has_velocities"] = omega is not None
    return out
