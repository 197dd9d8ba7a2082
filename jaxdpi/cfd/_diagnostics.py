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
    components = [float(np.abs(np.asarray(c)).max()) for c in state.u]
    out["max_speed"] = max(components)
    out["max_component_speeds"] = components  # (max|u_x|, max|u_y|, max|u_z|) [m/s]
    return out


def dissipation_rates(params: GasParams, state: GasState) -> dict:
    """Kinetic-energy dissipation rates of the spatial operators on ``state`` [W].

    Each rate is ``−ρ h³ Σ_faces (1 − χ) u · T(u)`` for one explicit tendency T
    (the discrete power it removes from the resolved flow; solid faces excluded):

    - ``resolved_viscous``: T = ∇·(ε ν (∇u + ∇uᵀ)), molecular viscosity only;
    - ``subgrid``: the part of the stress divergence due to ν_t (``state.nu_t``,
      the eddy viscosity of the last step) — what the model removes;
    - ``numerical_advection``: T = A_scheme(u) − A_central(u), the configured
      advection minus the central (kinetic-energy-conserving) discretisation of
      the same flux divergence, at the run's Δt: the dissipation the limiter adds.
      Zero by construction for ``advection="central"``.

    Only the first is a whole budget term of its own; the last two are the
    extra power removed by the model and by the limiter (up to their small
    share of the fluxes through the inlet and outlet faces). Ratios
    such as ``numerical_advection / subgrid`` say whether the scheme does the
    model's job (issue 13). Time-integration errors are not included.
    """
    import dataclasses

    import jax.numpy as jnp

    from jaxdpi.cfd import _momentum as mom

    cfg = params.config
    central = dataclasses.replace(cfg, advection="central")
    nu = params.nu
    visc_mol = mom.viscous(cfg, state.u, state.eps, nu)
    visc_all = mom.viscous(cfg, state.u, state.eps, nu + state.nu_t)
    adv = mom.advection(cfg, state.u, state.eps, params.dt)
    adv_c = mom.advection(central, state.u, state.eps, params.dt)
    weight = float(params.rho) * cfg.spacing**3

    def power(terms):
        return -weight * float(
            sum(jnp.sum((1.0 - c) * v * t) for c, v, t in zip(params.chi, state.u, terms))
        )

    return {
        "resolved_viscous": power(visc_mol),
        "subgrid": power(tuple(a - b for a, b in zip(visc_all, visc_mol, strict=True))),
        "numerical_advection": power(tuple(a - b for a, b in zip(adv, adv_c, strict=True))),
    }
