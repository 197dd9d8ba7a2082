"""A-priori test of the dynamic coefficient on the resolved decaying-turbulence field.

Question (GAS_VALIDATION_NOTES.md §A): on the 32³ grid the dynamic LES
dissipates too much and the no-model run tracks the 128³ reference better;
is Lilly's coefficient larger than the one the flow needs at that cut-off?

Method: rerun the recorded 128³ reference (ν = 0.004, k0 = 3, the same
random modes, steps and Δt as ``gas_decaying_turbulence.py --fine 128
--nu 0.004 --t-end 2``; its energies are checked against the recorded file)
and at t = 1.0 and 1.5 cut the field to the modes a coarse grid holds
(|k_i| < n_c/2, n_c = 32 and 16, the experiment's ``ke_lowpass``). For
each cut:

* the true sub-grid energy flux Π = −⟨τ_ij S̄_ij⟩, τ_ij = (u_i u_j)‾ − ū_i ū_j,
  spectrally on the 128³ grid at cell centres;
* the Smagorinsky coefficient that removes exactly Π:
  C_opt² = Π / (Δ² ⟨|S̄|³⟩) with Δ = L/n_c — with |S̄| spectral
  (``cs_needed_spectral``) and with the solver's own finite-difference |S̄|
  on the n_c³ staggered grid (``cs_needed_fd``, the one the LES uses);
* the dynamic coefficient the solver's Germano–Lilly procedure computes from
  the same ū sampled on the n_c³ grid (mean of the local C², and global
  least squares), i.e. what the LES would use for this resolved field.

If the procedure returns more than the needed coefficient at 32³ and about
the needed one at 16³, the over-dissipation at 32³ is the procedure's
(its scale-invariance assumption near the dissipation range), not the runs'.

Usage: python experiments/gas_apriori_cs.py [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax.numpy as jnp
import numpy as np

import jaxdpi  # noqa: F401  (x64)
from jaxdpi import cfd
from jaxdpi.cfd import _les, _pressure, turbulence
from jaxdpi.cfd import _staggered as st

HERE = os.path.dirname(__file__)
RESULTS = os.path.join(HERE, "results")
NU, N_FINE, T_END, N_OUT = 0.004, 128, 2.0, 20
ANALYSE_AT = (10, 15)  # output indices: t = 1.0, 1.5
COARSE = (32, 16)


def origin_coefficients(u):
    """Fourier coefficients (3, n, n, n) of the continuous field behind face arrays ``u``.

    Face component d sits at x_d = i h and (j + ½) h on the other axes; the
    coefficients are referred to the origin, so ``ifftn`` gives values at i h.
    """
    n = np.asarray(u[0]).shape[0]
    h = 2 * np.pi / n
    k = np.fft.fftfreq(n, 1.0 / n)
    out = []
    for d in range(3):
        c = np.fft.fftn(np.asarray(u[d]))
        for a in range(3):
            if a != d:
                shape = [1, 1, 1]
                shape[a] = n
                c = c * np.exp(-0.5j * k * h).reshape(shape)
        out.append(c)
    return np.stack(out)


def cut(coeff, n_c):
    """Keep the modes with |k_i| < n_c/2 (the coarse grid's), zero the rest."""
    n = coeff.shape[1]
    keep = np.abs(np.fft.fftfreq(n, 1.0 / n)) < n_c / 2
    mask = keep[:, None, None] & keep[None, :, None] & keep[None, None, :]
    return coeff * mask


def at_centres(coeff):
    """Values (3, n, n, n) at the cell centres (i + ½) h of the field with ``coeff``."""
    n = coeff.shape[1]
    h = 2 * np.pi / n
    k = np.fft.fftfreq(n, 1.0 / n)
    shift = np.exp(0.5j * h * (k[:, None, None] + k[None, :, None] + k[None, None, :]))
    return np.real(np.fft.ifftn(coeff * shift, axes=(1, 2, 3)))


def spectral_strain(coeff):
    """S̄_ij at the cell centres, dict (i, j) -> (n, n, n) [1/s]."""
    n = coeff.shape[1]
    k = np.fft.fftfreq(n, 1.0 / n)
    kv = [k[:, None, None], k[None, :, None], k[None, None, :]]
    h = 2 * np.pi / n
    shift = np.exp(0.5j * h * (kv[0] + kv[1] + kv[2]))
    grad = {
        (i, j): np.real(np.fft.ifftn(1j * kv[j] * coeff[i] * shift))
        for i in range(3)
        for j in range(3)
    }
    return {(i, j): 0.5 * (grad[(i, j)] + grad[(j, i)]) for i, j in _les._PAIRS}


def _norm(s):
    return np.sqrt(2 * sum(w * s[p] ** 2 for p, w in zip(_les._PAIRS, _les._WEIGHTS, strict=True)))


def subgrid_flux(coeff, n_c):
    """(Π, ⟨|S̄|³⟩ spectral) for the cut at n_c; Π = −⟨τ_ij S̄_ij⟩ [m²/s³]."""
    bar = cut(coeff, n_c)
    u = at_centres(coeff)
    ub = at_centres(bar)
    s = spectral_strain(bar)
    pi = 0.0
    for (i, j), w in zip(_les._PAIRS, _les._WEIGHTS, strict=True):
        prod = np.fft.fftn(u[i] * u[j])
        prod_bar = np.real(np.fft.ifftn(cut(prod[None], n_c)[0]))
        tau = prod_bar - ub[i] * ub[j]
        pi -= w * float(np.mean(tau * s[(i, j)]))
    return pi, float(np.mean(_norm(s) ** 3))


def _periodic_trapezoid(q, stride):
    """¼-½-¼ filter per axis with neighbours ``stride`` cells away (periodic box).

    Stride 1 is the solver's test filter (width 2Δ); stride 2 has twice its
    second moment per axis squared (width 4Δ), the second test filter of the
    scale-dependent procedure.
    """
    for axis in range(3):
        q = 0.25 * jnp.roll(q, stride, axis) + 0.5 * q + 0.25 * jnp.roll(q, -stride, axis)
    return q


def lilly_c2(cfg, u, stride, local):
    """Lilly's C² with the test filter of the given stride (α = 2 stride).

    ``local``: mean of the locally averaged ⟨LM⟩/⟨MM⟩ (as the solver);
    otherwise the global least-squares value. Stride 1 reproduces
    ``_les.lilly_coefficient`` (periodic box).
    """
    alpha2 = (2.0 * stride) ** 2
    uc = st.cell_velocity(cfg, u)
    sd = st.center_strain(cfg, u)
    s = {k: sd[k] for k in _les._PAIRS}
    sn = st.strain_norm(s)

    def f(q):
        return _periodic_trapezoid(q, stride)

    sh = {k: f(v) for k, v in s.items()}
    shn = st.strain_norm(sh)
    uh = [f(c) for c in uc]
    ll = {k: f(uc[k[0]] * uc[k[1]]) - uh[k[0]] * uh[k[1]] for k in _les._PAIRS}
    trace = (ll[(0, 0)] + ll[(1, 1)] + ll[(2, 2)]) / 3
    lm = mm = 0.0
    for (i, j), w in zip(_les._PAIRS, _les._WEIGHTS, strict=True):
        lij = ll[(i, j)] - (trace if i == j else 0.0)
        mij = 2 * cfg.spacing**2 * (f(sn * s[(i, j)]) - alpha2 * shn * sh[(i, j)])
        lm = lm + w * lij * mij
        mm = mm + w * mij * mij
    if not local:
        return float(jnp.sum(lm) / jnp.sum(mm))
    lm, mm = _periodic_trapezoid(lm, 1), _periodic_trapezoid(mm, 1)
    return float(jnp.mean(lm / mm))


def scale_dependent_cs(cfg, u, local=True):
    """(β, C_s) of the scale-dependent procedure, simplest form.

    Porté-Agel, Meneveau & Parlange, J. Fluid Mech. 415 (2000) 261: with a
    power law C²(Δ) ∝ Δ^φ, β = C²(4Δ)/C²(2Δ) and C²(Δ) = C²(2Δ)/β (β clipped
    at ≥ 1/8, as in their work); here β from two plain Lilly evaluations.
    """
    c2_2 = lilly_c2(cfg, u, 1, local)
    c2_4 = lilly_c2(cfg, u, 2, local)
    beta = max(c2_4 / c2_2, 0.125)
    return beta, float(np.sqrt(max(c2_2 / beta, 0.0)))


def coarse_faces(exp, coeff, n_c):
    """The cut field evaluated on the faces of the n_c³ staggered grid."""
    return tuple(jnp.asarray(f) for f in exp.sample_faces(coeff, n_c))


def analyse(exp, u_fine):
    coeff = origin_coefficients(u_fine)
    rows = {}
    for n_c in COARSE:
        delta = 2 * np.pi / n_c
        pi, s3_spec = subgrid_flux(coeff, n_c)
        params = cfd.periodic_box((n_c,) * 3, delta, nu=NU, dt=1e-3, model="dynamic")
        cfg = params.config
        uc = coarse_faces(exp, coeff, n_c)
        s_fd = st.strain_norm(st.center_strain(cfg, uc))
        s3_fd = float(jnp.mean(s_fd**3))
        c2, _ = _les.lilly_coefficient(cfg, uc)
        beta, cs_sd = scale_dependent_cs(cfg, uc)
        rows[str(n_c)] = {
            "scale_dependent_beta": beta,
            "cs_scale_dependent": cs_sd,
            "subgrid_flux": pi,
            "cs_needed_spectral": float(np.sqrt(max(pi, 0.0) / (delta**2 * s3_spec))),
            "cs_needed_fd": float(np.sqrt(max(pi, 0.0) / (delta**2 * s3_fd))),
            "cs_dynamic_mean_local": float(np.sqrt(max(float(jnp.mean(c2)), 0.0))),
            "cs_dynamic_global": exp.global_lilly_cs(cfg, uc),
            "coarse_ke": exp.kinetic_energy(uc),
        }
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(RESULTS, "gas_apriori_cs.json"))
    ap.add_argument(
        "--recorded",
        default=os.path.join(RESULTS, "gas_decaying_turbulence_nu004_fine128.json"),
        help="the recorded reference, to check this rerun against",
    )
    ap.add_argument(
        "--save-fields",
        default=None,
        help="folder to write the 128³ face velocities at the analysed times to (npz, ~50 MB each)",
    )
    args = ap.parse_args(argv)
    exp = turbulence
    coeff0 = exp.random_modes(N_FINE)
    # Same set-up as simulate(128, "none", ...) in the experiment, stepped by hand.
    h = exp.L / N_FINE
    faces = exp.sample_faces(coeff0, N_FINE)
    dt_cfl = 0.25 * h / max(np.abs(f).max() for f in faces)
    dt_diff = 0.05 * h * h / NU
    n_steps = int(np.ceil(T_END / min(dt_cfl, dt_diff) / N_OUT)) * N_OUT
    dt = T_END / n_steps
    params = cfd.periodic_box(
        (N_FINE,) * 3, h, nu=NU, dt=dt, model="none", advection="central", time_scheme="ab2"
    )
    ones = jnp.ones(params.config.shape)
    u0, _ = _pressure.project(params.config, tuple(jnp.asarray(f) for f in faces), ones, ones, dt)
    state = cfd.init_state(params, u0)
    with open(args.recorded) as f:
        recorded = json.load(f)
    ref = (
        next(r for r in recorded["runs"].values() if r.get("n") == N_FINE)
        if "runs" in recorded
        else recorded
    )
    out = {"nu": NU, "fine": N_FINE, "dt": dt, "times": {}}
    t0 = time.perf_counter()
    for k_out in range(1, max(ANALYSE_AT) + 1):
        state = cfd.advance_jit(params, state, n_steps // N_OUT)
        ke = exp.kinetic_energy(state.u)
        print(
            f"t = {float(state.t):.2f}: KE {ke:.6f} (recorded {ref['ke'][k_out]:.6f}), "
            f"{time.perf_counter() - t0:.0f} s",
            flush=True,
        )
        if k_out in ANALYSE_AT:
            if args.save_fields:
                os.makedirs(args.save_fields, exist_ok=True)
                path = os.path.join(args.save_fields, f"fine_t{float(state.t):.2f}.npz")
                np.savez(path, *[np.asarray(c) for c in state.u])
            rows = analyse(exp, state.u)
            out["times"][f"{float(state.t):.2f}"] = {
                "ke_fine": ke,
                "ke_recorded": ref["ke"][k_out],
                **rows,
            }
            for n_c, r in rows.items():
                print(
                    f"  {n_c}^3 cut: flux {r['subgrid_flux']:.4f}, C_s needed {r['cs_needed_fd']:.3f} "
                    f"(FD |S|) / {r['cs_needed_spectral']:.3f} (spectral |S|), dynamic "
                    f"{r['cs_dynamic_mean_local']:.3f} (mean local) / {r['cs_dynamic_global']:.3f} "
                    f"(global), scale-dependent {r['cs_scale_dependent']:.3f} "
                    f"(beta {r['scale_dependent_beta']:.3f})",
                    flush=True,
                )
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out + ".tmp", "w") as f:
        json.dump(out, f, indent=2)
    os.replace(args.out + ".tmp", args.out)


if __name__ == "__main__":
    main()
