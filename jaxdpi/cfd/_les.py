"""Sub-grid eddy viscosity: Smagorinsky and dynamic Germano–Lilly.

Both return ν_t at cell centres, shape ``config.shape`` [m²/s], with the filter
width Δ = h (cubic cells, so Δ = cell volume^(1/3) as in the authors' OpenFOAM
case). The Smagorinsky form is jax-cfd's ``smagorinsky_viscosity`` (ν_t =
(C_s Δ)² |S| with |S| from the forward-difference strain interpolated to cell
centres); it is re-expressed here on arrays because jax-cfd's version accepts
periodic boxes only — ``tests/cfd/test_cfd_adapter.py`` checks the two agree.

Dynamic procedure: Germano et al., Phys. Fluids A 3 (1991) 1760, with Lilly's
least-squares coefficient, Phys. Fluids A 4 (1992) 633:
``C² = ⟨L_ij M_ij⟩ / ⟨M_ij M_ij⟩``, ``L_ij = F(u_i u_j) − F(u_i) F(u_j)``,
``M_ij = 2Δ² (F(|S| S_ij) − (Δ̂/Δ)² |F(S)| F(S)_ij)``, test filter F of width
Δ̂ = 2Δ (``GasConfig.test_filter_ratio``)
(trapezoidal ¼-½-¼ in each direction), ⟨·⟩ a further application of F (local
averaging over the 27-cell neighbourhood).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.cfd import _staggered as st
from jaxdpi.cfd._config import GasConfig

# Guard against C² blowing up where both ⟨LM⟩ and ⟨MM⟩ vanish (quiescent or
# solid cells); C = 1 is far above any physical value (0.1–0.25).
_C2_MAX = 1.0


def smagorinsky(config: GasConfig, u, cs):
    """ν_t = (C_s Δ)² |S| [m²/s]; ``cs`` is a traced scalar."""
    s = st.center_strain(config, u)
    return (cs * config.spacing) ** 2 * st.strain_norm(s)


def _filter_pass(q, axis: int, periodic: bool):
    """One ¼-½-¼ pass along ``axis``; zero-gradient (or periodic) ghosts.

    The interior and the two end planes are computed from slices of ``q`` and
    joined once, instead of padding ``q`` and slicing the padded copy: XLA on
    CPU materialised every padded copy (one per consumer) of the stacked
    fields, and that memory traffic dominated the dynamic procedure. Same
    arithmetic and order as padding, so the values are bit for bit the same.
    """
    n = q.shape[axis]

    def take(a, b):
        return st._take(q, axis, a, b)

    below, above = (take(n - 1, n), take(0, 1)) if periodic else (take(0, 1), take(n - 1, n))
    lo = 0.25 * below + 0.5 * take(0, 1) + 0.25 * take(1, 2)
    mid = 0.25 * take(0, n - 2) + 0.5 * take(1, n - 1) + 0.25 * take(2, n)
    hi = 0.25 * take(n - 2, n - 1) + 0.5 * take(n - 1, n) + 0.25 * above
    return jnp.concatenate([lo, mid, hi], axis=axis)


def filter_2delta(config: GasConfig, q):
    """Trapezoidal test filter of width 2Δ (¼, ½, ¼ per axis) on cell fields.

    ``q`` has shape ``(..., nx, ny, nz)`` (leading axes batch several fields).
    Zero-gradient ghosts at non-periodic box faces.
    """
    lead = q.ndim - 3
    for axis in range(3):
        q = _filter_pass(q, lead + axis, config.periodic(axis))
    return q


_PAIRS = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
_WEIGHTS = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])


def _norm(s):
    """|S| = sqrt(2 S_ij S_ij) for a stacked (6, ...) tensor in _PAIRS order."""
    return st.safe_sqrt(2 * jnp.tensordot(_WEIGHTS, s**2, axes=1))


def lilly_coefficient(config: GasConfig, u):
    """Dynamic coefficient field C² (cell centres, dimensionless, may be < 0).

    Returns ``(c2, s_norm)`` where ``s_norm`` is |S| at cell centres [1/s].
    """
    delta = config.spacing
    ratio2 = config.test_filter_ratio**2  # (Δ̂/Δ)², 4 by default
    uc = st.cell_velocity(config, u)
    sd = st.center_strain(config, u)
    s = jnp.stack([sd[k] for k in _PAIRS])
    s_norm = _norm(s)
    uu = [uc[i] * uc[j] for i, j in _PAIRS]
    # One field at a time: stacking the 21 inputs into one array cost a full
    # copy and slower passes (whole coefficient at 0.2 mm: 0.46 s against
    # 0.69 s stacked and 1.98 s with the former padded filter, minima under
    # load; values bit for bit the same).
    fields = [*s, *uc, *uu, *(s_norm * s)]
    filtered = [filter_2delta(config, f) for f in fields]
    s_hat, u_hat, uu_hat, ss_hat = filtered[:6], filtered[6:9], filtered[9:15], filtered[15:]
    s_hat_norm = _norm(jnp.stack(s_hat))
    trace = sum(uu_hat[i] - u_hat[i] ** 2 for i in range(3)) / 3
    lm = mm = 0.0
    for k, (i, j) in enumerate(_PAIRS):
        weight = 1.0 if i == j else 2.0
        l_ij = uu_hat[k] - u_hat[i] * u_hat[j] - (trace if i == j else 0.0)
        m_ij = 2 * delta**2 * (ss_hat[k] - ratio2 * s_hat_norm * s_hat[k])
        lm = lm + weight * l_ij * m_ij
        mm = mm + weight * m_ij * m_ij
    lm, mm = filter_2delta(config, lm), filter_2delta(config, mm)
    # Double-where keeps gradients finite where ⟨MM⟩ = 0.
    ok = mm > 1e-300
    c2 = jnp.where(ok, lm / jnp.where(ok, mm, 1.0), 0.0)
    return jnp.minimum(c2, _C2_MAX), s_norm


def eddy_viscosity(config: GasConfig, u, cs, nu, fluid, c2_old, n_step):
    """ν_t of the configured model, with ν + ν_t clipped at ≥ 0 and ν_t = 0 in solid.

    Args:
      u: face velocities [m/s]; cs: Smagorinsky constant (``"smagorinsky"``);
      nu: molecular ν [m²/s]; fluid: cell fluid fraction (1 − χ);
      c2_old: dynamic C² from the previous update; n_step: step counter.
    Returns:
      ``(nu_t, c2)``: ν_t at cell centres [m²/s] and the C² field in use.
      The dynamic C² is recomputed every ``config.dynamic_every`` steps (the
      coefficient varies on the eddy turnover time, far slower than Δt);
      ν_t = C² Δ² |S| uses the current |S| at every step.
    """
    if config.model == "none":
        return jnp.zeros(config.shape), c2_old
    if config.model == "smagorinsky":
        c2 = jnp.broadcast_to(cs**2, config.shape)
        s_norm = st.strain_norm(st.center_strain(config, u))
    else:
        c2 = jax.lax.cond(
            n_step % config.dynamic_every == 0,
            lambda: lilly_coefficient(config, u)[0],
            lambda: c2_old,
        )
        s_norm = st.strain_norm(st.center_strain(config, u))
    nut = c2 * config.spacing**2 * s_norm
    return jnp.maximum(nut, -nu) * fluid, c2
