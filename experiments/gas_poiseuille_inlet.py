"""Hagen–Poiseuille flow behind a uniform inlet in a penalised round pipe (Re = 100).

A straight pipe (D = 1 m, length ``--length`` = 15 D along x, ν = 0.01 m²/s,
ρ = 1 kg/m³, bulk speed U = 1 m/s, so Re = U D / ν = 100) is built with the
screen-haler's boundary machinery (:func:`jaxdpi.cfd.straight_pipe`): a
uniform-velocity inlet on the open part of the x = 0 box face, the
zero-gradient / p = 0 outlet at x = 15 D, the pipe wall as the penalised
indicator; van Leer advection, forward Euler, no sub-grid model (the
defaults of the screen-haler set-up, laminar). The gas starts at rest, the
inlet ramps up over 10 steps, and the run lasts ``--t-end`` (default
20 D/U: > 1 flow-through time and ≈ 4.6 time constants R²/(5.78 ν) of the
slowest viscous mode; the change of the window values over the last tenth of
the run is recorded).

Entrance length ≈ 0.06 Re D = 6 D (Durst et al., J. Fluids Eng. 127 (2005)
1154: 5.8 D at Re = 100, where the centreline speed is within 1 % of 2U), so
the window is x ∈ [10 D, 14 D] (``--window``), 1 D before the outlet. There
the centreline speed and the axial pressure gradient are compared with the
Hagen–Poiseuille solution for the imposed flux (e.g. F. M. White, *Viscous
Fluid Flow*, 3rd ed., §3-3.3): u_c = 2 U, −dp/dx = 32 μ U / D².

* centreline speed: mean over the window's x-faces of the four face values
  around the axis (the axis falls between four faces, at r = h/√2, so for a
  parabola this reads u_c (1 − h²/(2R²)): −0.78 % at 16 cells across, as in
  the periodic test); also reported: ``centreline_fit``, the r = 0 value of
  a least-squares fit u = a + b r² to the window-averaged x-faces with
  r ≤ R/2 (no sampling offset);
* pressure gradient: least-squares slope of the mean of the four cells
  around the axis, over the cells whose centres lie in the window.

Also recorded: u_c(x) and p(x) along the axis, the inlet flux and the gas
flux (faces with χ < ½) through the outlet.

The case is :func:`jaxdpi.cfd.validation.inlet_pipe`.

Usage: python experiments/gas_poiseuille_inlet.py [--cells 8 16 24] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import os

from jaxdpi.cfd.validation import INLET_LENGTH as LENGTH
from jaxdpi.cfd.validation import INLET_WINDOW as WINDOW
from jaxdpi.cfd.validation import inlet_pipe

RESULTS = os.path.join(os.path.dirname(__file__), "results")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[8, 16, 24])
    ap.add_argument("--t-end", type=float, default=20.0, help="run time in D/U")
    ap.add_argument("--model", default="none")
    ap.add_argument("--length", type=float, default=LENGTH, help="pipe length in D")
    ap.add_argument("--window", type=float, nargs=2, default=WINDOW, help="developed part, in D")
    ap.add_argument("--out", default=os.path.join(RESULTS, "gas_poiseuille_inlet.json"))
    args = ap.parse_args(argv)
    rows = []
    for n in args.cells:
        row = inlet_pipe(
            n,
            args.t_end,
            model=args.model,
            length=args.length,
            window=tuple(args.window),
            log=lambda s: print(s, flush=True),
        )
        rows.append(row)
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out + ".tmp", "w") as f:
            json.dump(rows, f, indent=1)
        os.replace(args.out + ".tmp", args.out)
    return rows


if __name__ == "__main__":
    main()
