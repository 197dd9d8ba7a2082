"""Laminar Poiseuille flow in a round pipe along the lattice diagonal (issue 13).

Pipe along (1, 1, 1)/√3 in a periodic cube (:func:`jaxdpi.cfd._setup.diagonal_pipe`;
the case itself is :func:`jaxdpi.cfd.validation.diagonal_pipe_case`),
driven by a body acceleration G along the axis. Analytic solution (White,
*Viscous Fluid Flow*, §3-3.3): u(r) = G (R² − r²)/(4ν), u_c = G R²/(4ν),
Q = π G R⁴/(8ν), Re = U_mean D/ν with U_mean = G R²/(8ν).

Measured, after the flow is steady (started from the analytic profile, run
until the flux changes by < 1e-7 relative per 0.05 R²/ν, at most 3 R²/ν):

* flux Q = ∫ u·e dV / (pipe length in the box), and the effective radius
  R_Q = R (Q/Q_exact)^(1/4), offset (R_Q − R)/h;
* centreline u_c from a least-squares fit u_ax = a + b r² over all faces with
  r ≤ R/2 (u_ax = u_d √3 on the faces of component d), R_c = R (a/u_c)^(1/2);
* Δt dependence: the same case at half the step (``--dt-half``).

Usage: python experiments/gas_diagonal_pipe.py --cells 8 16 --re 1 10 100 \
           --schemes van_leer:euler central:ab2 [--dt-half] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import os

from jaxdpi.cfd.validation import diagonal_pipe_case as run_case

RESULTS = os.path.join(os.path.dirname(__file__), "results")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[8, 16])
    ap.add_argument("--re", type=float, nargs="+", default=[1.0, 10.0, 100.0])
    ap.add_argument(
        "--schemes", nargs="+", default=["van_leer:euler", "van_leer:ab2", "central:ab2"]
    )
    ap.add_argument("--dt-half", action="store_true", help="also run each case at Δt/2")
    ap.add_argument("--out", default=os.path.join(RESULTS, "gas_diagonal_pipe.json"))
    args = ap.parse_args(argv)
    logf = open(os.path.splitext(args.out)[0] + ".log", "a")

    def log(msg):
        print(msg, flush=True)
        logf.write(msg + "\n")
        logf.flush()

    rows = []
    for n in args.cells:
        for re in args.re:
            for sch in args.schemes:
                adv, ts = sch.split(":")
                for f in (0.9, 0.45) if args.dt_half else (0.9,):
                    rows.append(run_case(n, re, adv, ts, f, log))
                    with open(args.out, "w") as fh:
                        json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
