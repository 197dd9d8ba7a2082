"""Neighbour and contact counts of the LAMMPS anchor data files (a check on the log figures).

Counts pairs within r_i + r_j + skin (the LAMMPS granular neighbour criterion, with the skins of
in.bench_b / in.bench_a) and contacts (distance < r_i + r_j), per atom and per type.
Needs scipy.  Usage: python benchmarks/lammps_neighbour_stats.py [anchor_dir]
"""

import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from jaxdpi.io.lammps_data import read_lammps_data  # noqa: E402

CASES = [("b_agglom", 0.5e-6), ("a_packed", 7.0e-6)]  # data file, neighbour skin [m]


def stats(path, skin):
    d = read_lammps_data(path)
    x, r, t = d["positions"], d["diameter"] / 2, d["types"]
    n = len(x)
    i, j = cKDTree(x).query_pairs(2 * r.max() + skin, output_type="ndarray").T
    dist = np.linalg.norm(x[i] - x[j], axis=1)
    nb = dist < r[i] + r[j] + skin
    ct = dist < r[i] + r[j]

    def per_atom(mask):
        return np.bincount(i[mask], minlength=n) + np.bincount(j[mask], minlength=n)

    cn, cc = per_atom(nb), per_atom(ct)
    print(
        f"{Path(path).name}: N={n}, neighbour pairs (skin {skin:g} m) {nb.sum()} -> "
        f"{nb.sum() / n:.4f}/atom half list, {2 * nb.sum() / n:.4f}/atom full list; "
        f"contacts {ct.sum()} -> mean coordination {2 * ct.sum() / n:.4f}"
    )
    for ty in np.unique(t):
        m = t == ty
        print(
            f"   type {ty} (d={d['diameter'][m][0]:g} m, n={m.sum()}): neighbours mean "
            f"{cn[m].mean():.2f} max {cn[m].max()}, contacts mean {cc[m].mean():.2f} "
            f"max {cc[m].max()}"
        )
    tt = np.sort(np.stack([t[i], t[j]], 1), 1)
    types = np.unique(t)
    if len(types) > 1:
        for a in types:
            for b in types[types >= a]:
                m = (tt[:, 0] == a) & (tt[:, 1] == b)
                print(f"   pairs {a}-{b}: neighbours {(nb & m).sum()}, contacts {(ct & m).sum()}")


if __name__ == "__main__":
    anchors = (
        Path(sys.argv[1])
        if len(sys.argv) > 1
        else (Path(__file__).resolve().parent.parent.parent / "shared" / "anchors" / "lammps")
    )
    for name, skin in CASES:
        stats(anchors / f"{name}.data", skin)
