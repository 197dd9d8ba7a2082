"""Time-step stability of the gas scheme as configured (von Neumann analysis).

Linearise the explicit momentum step about a uniform velocity a (component
magnitudes a_d) with a uniform viscosity ν. With C_d = a_d Δt/h and
D = ν Δt/h², a Fourier mode exp(i θ·j) of the spatial operator times Δt is

    z(θ) = Σ_d [ −C_d (1 − cos θ_d)(1 − φ (1 − C_d)) − i C_d sin θ_d
                 − 2 D (1 − cos θ_d) ]                                 (van Leer)
    z(θ) = Σ_d [ −i C_d sin θ_d − 2 D (1 − cos θ_d) ]                  (central)

where φ is the limiter value: the flux a (q_up + ½ φ (1 − C) Δq) of
:func:`jaxdpi.cfd._momentum._limited_flux` is first-order upwind at φ = 0
(extrema, odd–even modes: the limiter switches off there) and Lax–Wendroff at
φ = 1 (smooth, linear data). Forward Euler multiplies a mode by g = 1 + z;
Adams–Bashforth 2 by the larger root of g² − (1 + 3z/2) g + z/2 = 0. The step
is stable when |g| ≤ 1 for every θ (and, for van Leer, both φ). The
pressure projection only removes modes, so it does not enter.

Closed forms (exact for the linearised scheme; checked against the scan in
tests/cfd/test_cfd_time_step.py):

* Euler + van Leer, upwind branch: Σ_d C_d + 6 D ≤ 1 (derived). Sufficient
  because at φ = 0 g = (1 − ΣC − 6D) + Σ_d [C_d e^{−iθ_d} + D (e^{iθ_d} +
  e^{−iθ_d})] is a convex combination of unit numbers; necessary from the
  mode θ = (π, π, π), g = 1 − 2 (ΣC + 6D). This is the whole bound for flow
  along a grid axis (measured: no growth at 0.95 of it). In flow oblique to
  the grid the smooth branch binds: the Lax–Wendroff correction applied
  direction by direction lacks the cross-derivative part of (a·∇)² Δt/2, so
  at φ = 1 long waves grow (|g|² − 1 ~ C² θ² − 2 D θ²) at *every* Δt unless
  ν Δt/h² ≳ C²/2. The limited scheme does not follow φ = 1 exactly: measured
  on a random perturbation of a diagonal flow it grows from 0.45–0.55 × the
  upwind bound on; the advisor scans the branch φ = ¾ (:data:`EFFECTIVE_PHI`),
  which gives 0.34–0.50 × there (measured bound, not derived).
* Euler + central: 6 D ≤ 1 and Σ_d C_d² ≤ 2 D, i.e. Δt ≤ 2ν/|a|² (central
  differences add no dissipation; forward Euler needs the viscous one:
  Hindmarsh, Gresho & Griffiths, Int. J. Numer. Meth. Fluids 4 (1984) 853).
* Adams–Bashforth 2: no closed form; the largest stable Δt is found by
  bisection on the scan (van Leer: φ = 0, ¾ and 1; the upwind one binds, at
  ΣC ≤ 0.5 without viscosity). Its real-axis interval is [−1, 0], so the diffusion
  limit alone is 12 D ≤ 1; with central advection and no viscosity it is
  (weakly) unstable at any Δt.

The sub-grid viscosity varies in space; for diffusion the largest ν_eff is
the worst case, for central advection the smallest, so the advisor takes the
smaller of the steps at ν and at ν + ν_t,max.
"""

from __future__ import annotations

import functools

import numpy as np

SCAN_POINTS = 41  # θ samples per axis over [−π, π] (includes 0, ±π/2, ±π)
GROWTH_TOL = 1e-9  # |g| − 1 allowed per step in the scan (round-off, weak modes)
# Limiter value standing for smooth data in the Euler + van Leer bound: the
# Lax–Wendroff branch (φ = 1) is unstable in oblique flow at any Δt, the real
# limited scheme is not; φ = ¾ bounds the measured thresholds from below
# (random perturbation on a uniform flow, 8³, 300 steps; fraction of the upwind
# bound at which it starts to grow: diagonal (1,1,1) 0.45–0.55 at ν Δt/h² small,
# (1,1,0) 0.45–0.65; the φ = ¾ scan gives 0.34–0.50 there, aligned flow 1.0).
EFFECTIVE_PHI = 0.75
EULER_LIMITER_BRANCHES = (0.0, EFFECTIVE_PHI)


@functools.lru_cache(maxsize=1)
def _modes():
    th = np.linspace(-np.pi, np.pi, SCAN_POINTS)
    t = np.stack(np.meshgrid(th, th, th, indexing="ij"), axis=0).reshape(3, -1)
    return 1.0 - np.cos(t), np.sin(t)


def _symbols(c, d, advection, phis=(0.0, 1.0)):
    """z(θ) (Δt × the operator's symbol) for Courant numbers c (3,) and D."""
    one_minus_cos, sin = _modes()
    diff = -2.0 * d * one_minus_cos.sum(axis=0)
    imag = -1j * (c[:, None] * sin).sum(axis=0)
    if advection == "central":
        return [diff + imag]
    out = []
    for phi in phis:
        real = -(c[:, None] * one_minus_cos * (1.0 - phi * (1.0 - c[:, None]))).sum(axis=0)
        out.append(diff + real + imag)
    return out


def growth(dt, spacing, velocity, nu, advection="van_leer", time_scheme="euler", phis=None):
    """Largest |g| per step over all Fourier modes of the linearised scheme.

    ``phis``: limiter values of the van Leer branches scanned (default: the
    upwind branch for Euler, upwind and Lax–Wendroff for AB2).
    """
    if phis is None:
        phis = EULER_LIMITER_BRANCHES if time_scheme == "euler" else (0.0, EFFECTIVE_PHI, 1.0)
    c = _components(velocity) * dt / spacing
    d = nu * dt / spacing**2
    worst = 0.0
    for z in _symbols(c, d, advection, phis):
        if time_scheme == "ab2":
            b = 1.0 + 1.5 * z
            disc = np.sqrt(b * b - 2.0 * z)
            g = np.maximum(np.abs(0.5 * (b + disc)), np.abs(0.5 * (b - disc)))
        else:
            g = np.abs(1.0 + z)
        worst = max(worst, float(g.max()))
    return worst


def _components(velocity):
    """Component magnitudes (3,) of a scalar (one axis) or 3-vector velocity."""
    v = np.abs(np.asarray(velocity, dtype=float))
    if v.ndim == 0:
        return np.array([float(v), 0.0, 0.0])
    if v.shape != (3,):
        raise ValueError(f"velocity must be a number or 3 components, got shape {v.shape}")
    return v


def _bisect(spacing, a, nu, advection, time_scheme, hi):
    """Largest stable Δt below ``hi`` (log bisection on the scan, 1e-4 relative)."""
    if growth(hi, spacing, a, nu, advection, time_scheme) <= 1 + GROWTH_TOL:
        return float(hi)
    lo = 1e-8 * hi
    if growth(lo, spacing, a, nu, advection, time_scheme) > 1 + GROWTH_TOL:
        return 0.0  # (central advection with AB2 and no viscosity)
    while hi / lo > 1 + 1e-4:
        mid = np.sqrt(lo * hi)
        if growth(mid, spacing, a, nu, advection, time_scheme) > 1 + GROWTH_TOL:
            hi = mid
        else:
            lo = mid
    return float(lo)


def _stable_dt_one(spacing, a, nu, advection, time_scheme):
    h2 = spacing**2
    rate = a.sum() / spacing + 6.0 * nu / h2  # 1/Δt of the upwind bound ΣC + 6D = 1
    if rate == 0:
        return float("inf")
    if time_scheme == "euler" and advection == "central":
        limits = [h2 / (6.0 * nu)] if nu > 0 else [0.0]
        speed2 = float((a * a).sum())
        if speed2 > 0:
            limits.append(2.0 * nu / speed2)
        return min(limits)
    # van Leer: the upwind bound caps Δt (and is the answer for grid-aligned
    # flow); oblique flow is bounded by the φ = ¾ branch (module docstring).
    hi = 1.0 / rate if time_scheme == "euler" else 2.0 / rate
    return _bisect(spacing, a, nu, advection, time_scheme, hi)


def stable_time_step(
    spacing, velocity, nu, nu_t_max=0.0, advection="van_leer", time_scheme="euler"
):
    """Largest Δt [s] for which the linearised scheme does not amplify any mode.

    Args:
      spacing: h [m]; velocity: the largest velocity the flow reaches [m/s],
        a number (flow along one grid axis) or its 3 component magnitudes
        (|a_x|, |a_y|, |a_z|) (for a speed U in an unknown direction pass
        U/√3 each: the diagonal is the worst case for upwinding);
      nu: molecular viscosity [m²/s]; nu_t_max: largest sub-grid viscosity;
      advection, time_scheme: as :class:`jaxdpi.cfd.GasConfig`.
    """
    a = _components(velocity)
    nus = (nu,) if nu_t_max <= 0 else (nu, nu + nu_t_max)
    return min(_stable_dt_one(spacing, a, n, advection, time_scheme) for n in nus)
