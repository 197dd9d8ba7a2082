"""Hagen–Poiseuille refinement study in the penalised round pipe (Re = 100).

Records the centreline-velocity and pressure-drop errors against the
analytic solution (White, *Viscous Fluid Flow*, §3-3.3) for 8–24 cells
across, in experiments/results/gas_poiseuille.json.

Usage: python experiments/gas_poiseuille.py [--cells 8 12 16 24]
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests", "cfd"))

from test_cfd_poiseuille import _developed_pipe  # noqa: E402

RESULTS = os.path.join(os.path.dirname(__file__), "results")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[8, 12, 16, 24])
    args = ap.parse_args(argv)
    rows = []
    for n in args.cells:
        err_uc, err_dp = _developed_pipe(n)
        rows.append({"cells_across": n, "centreline_error": err_uc, "pressure_drop_error": err_dp})
        print(
            f"{n:3d} cells across: centreline {100 * err_uc:+.2f} %, "
            f"pressure drop {100 * err_dp:+.2f} %"
        )
    os.makedirs(RESULTS, exist_ok=True)
    path = os.path.join(RESULTS, "gas_poiseuille.json")
    with open(path + ".tmp", "w") as f:
        json.dump(rows, f, indent=2)
    os.replace(path + ".tmp", path)


if __name__ == "__main__":
    main()
