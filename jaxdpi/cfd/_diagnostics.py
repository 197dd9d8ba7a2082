"""Host-side diagnostics of a gas state (numpy; outside jit)."""

from __future__ import annotations

import numpy as np

from jaxdpi.cfd import _staggered as st
from jaxdpi.cfd._step import GasParams, GasState


def cell_fields(params: GasParams, state: GasState) -> dict:
    """Cell-centred output fields: velocity (nx, ny, nz, 3) [m/s], p [Pa], nu_t, eps."""
    uc = st.cell_velocity(params.config, state.u)
    return {
        "velocity": np.stack([np.asarray(c) for c in uc], axis=-1),
        "pressure": np.asarray(state.p),
        "nu_t": np.asarray(state.nu_t),
        "eps": np.asarray(state.eps),
        "solid": np.asarray(params.chi_c),
    }


def inlet_outlet(params: GasParams, state: GasState) -> dict:
    """Inlet flux, gas flux through the outlet box face, and Δp inlet–outlet.

    Inlet/outlet pressures are means over gas cells (χ < ½) of the first cell
    layer under the inlet and at the outlet face. Fluxes in m³/s, Δp in Pa.
    """
    cfg = params.config
    h = cfg.spacing
    out = {}
    if cfg.inlet is not None:
        axis, side = cfg.inlet
        idx = -1 if side == 1 else 0
        un = np.take(np.asarray(state.u[axis]), idx, axis=axis)
        out["q_in"] = float(abs(un.sum()) * h * h)
        gas = np.take(np.asarray(params.chi_c), idx, axis=axis) < 0.5
        out["p_in"] = float(np.take(np.asarray(state.p), idx, axis=axis)[gas].mean())
    for d, sides in enumerate(cfg.bc):
        for s, kind in enumerate(sides):
            if kind == "outlet":
                idx = 0 if s == 0 else -1
                un = np.take(np.asarray(state.u[d]), idx, axis=d)
                gas = np.take(np.asarray(params.chi[d]), idx, axis=d) < 0.5
                out["q_out"] = float(abs((un * gas).sum()) * h * h)
                gas_c = np.take(np.asarray(params.chi_c), idx, axis=d) < 0.5
                out["p_out"] = float(np.take(np.asarray(state.p), idx, axis=d)[gas_c].mean())
    if "p_in" in out and "p_out" in out:
        out["dp"] = out["p_in"] - out["p_out"]
    out["max_speed"] = float(max(np.abs(np.asarray(c)).max() for c in state.u))
    return out
