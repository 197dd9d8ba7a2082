"""Decaying isotropic turbulence in a periodic box of side 2π: the LES validation case.

A random solenoidal field with the spectrum E(k) ∝ k⁴ exp(−2 (k/k0)²) and u_rms = 1
(:func:`random_modes`) starts several runs through the same ``step`` function
(:func:`simulate`): a fine reference without a model and coarse runs with and without
the dynamic Germano–Lilly model. :func:`decay_summary` compares them: the dynamic
coefficient should settle at C_s ≈ 0.1–0.25 (Germano et al., Phys. Fluids A 3 (1991)
1760; Lilly, Phys. Fluids A 4 (1992) 633; Pope, *Turbulent Flows* (2000) §13.4), and
the coarse LES should follow the fine run's low-pass energy better than the same coarse
grid without a model. The table is experiments/gas_decaying_turbulence.py; no files are
written here.
"""

from __future__ import annotations

import dataclasses
import time

import jax.numpy as jnp
import numpy as np

from jaxdpi.cfd import _les, _pressure
from jaxdpi.cfd import _staggered as st
from jaxdpi.cfd._setup import periodic_box
from jaxdpi.cfd._step import advance_jit, init_state

__all__ = [
    "L",
    "decay_summary",
    "global_lilly_cs",
    "kinetic_energy",
    "lowpass_energy",
    "random_modes",
    "rms_deviation",
    "sample_faces",
    "shell_spectrum",
    "simulate",
]

L = 2 * np.pi  # box side [m]


def random_modes(n_max, k0=3.0, seed=0):
    """Fourier coefficients (3, n, n, n) of a solenoidal field, u_rms = 1 on the n_max grid."""
    rng = np.random.default_rng(seed)
    k = np.fft.fftfreq(n_max, 1.0 / n_max)
    kx, ky, kz = np.meshgrid(k, k, k, indexing="ij")
    kk = np.sqrt(kx**2 + ky**2 + kz**2)
    amp = np.where(kk > 0, kk**2 * np.exp(-((kk / k0) ** 2)) / np.maximum(kk, 1e-30), 0.0)
    coeff = (rng.normal(size=(3,) + kk.shape) + 1j * rng.normal(size=(3,) + kk.shape)) * amp
    kvec = np.stack([kx, ky, kz])
    coeff -= kvec * np.sum(kvec * coeff, axis=0) / np.maximum(kk**2, 1e-30)  # solenoidal
    u = np.real(np.fft.ifftn(coeff, axes=(1, 2, 3)))
    return coeff / np.sqrt(np.mean(u**2) * 3 / 3)


def sample_faces(coeff, n):
    """Evaluate the modes with |k| < n/2 on the faces of an n³ staggered grid."""
    n_max = coeff.shape[1]
    k = np.fft.fftfreq(n_max, 1.0 / n_max)
    keep = np.abs(k) < n / 2
    sub = coeff[:, keep][:, :, keep][:, :, :, keep]
    ks = k[keep]
    h = L / n
    faces = []
    for d in range(3):
        x = [(np.arange(n) + (0.0 if a == d else 0.5)) * h for a in range(3)]
        # separable inverse transform at arbitrary (staggered) points
        ex = [np.exp(1j * np.outer(xa, ks)) for xa in x]
        val = np.einsum("abc,ia,jb,kc->ijk", sub[d], ex[0], ex[1], ex[2], optimize=True)
        faces.append(np.real(val) * (n / n_max) ** 0 / n_max**3)
    return faces


def kinetic_energy(u):
    """Kinetic energy per unit mass, ½ ⟨|u|²⟩ over the faces of each component [m²/s²]."""
    return 0.5 * sum(float(jnp.mean(c**2)) for c in u)


def lowpass_energy(u, n_coarse):
    """Kinetic energy of the modes a n_coarse³ grid can hold (|k_i| < n_coarse/2)."""
    total = 0.0
    for c in u:
        c = np.asarray(c)
        n = c.shape[0]
        k = np.abs(np.fft.fftfreq(n, 1.0 / n))
        keep = k < n_coarse / 2
        spec = np.abs(np.fft.fftn(c)) ** 2 / n**6
        total += spec[keep][:, keep][:, :, keep].sum()
    return 0.5 * float(total)


def shell_spectrum(u):
    """Shell-averaged energy spectrum E(k), k = 1 … n/2 (Σ_k E(k) ≈ kinetic energy).

    ``u``: the 3 face arrays of an n³ periodic grid (each treated as a
    periodic sample of its component; the staggering only shifts phases).
    """
    n = np.asarray(u[0]).shape[0]
    k = np.fft.fftfreq(n, 1.0 / n)
    kk = np.sqrt(sum(g**2 for g in np.meshgrid(k, k, k, indexing="ij")))
    dens = sum(np.abs(np.fft.fftn(np.asarray(c))) ** 2 for c in u) / n**6
    shell = np.rint(kk).astype(int).ravel()
    e = np.bincount(shell, weights=0.5 * dens.ravel(), minlength=n)
    return e[1 : n // 2 + 1].tolist()


def simulate(
    n,
    model,
    coeff,
    nu,
    t_end,
    n_out=20,
    advection="central",
    time_scheme="ab2",
    n_coarse=None,
    ratio=2.0,
    lowpass_sizes=(),
    spectra=False,
):
    """Decay of the field ``coeff`` (:func:`random_modes`) on an n³ grid of side 2π.

    One run of :func:`jaxdpi.cfd.periodic_box` with sub-grid ``model`` ('none',
    'dynamic', ...), viscosity ``nu`` [m²/s], ``advection`` and ``time_scheme``, from
    the modes |k| < n/2 (:func:`sample_faces`, then projected) to ``t_end`` [s] in
    ``n_out`` equal outputs. Δt = ``t_end`` / steps with steps the smallest multiple of
    ``n_out`` keeping Δt ≤ min(0.25 h/max|u₀|, 0.05 h²/ν) (AB2 halves the explicit
    diffusion limit). ``ratio``: the test-filter ratio Δ̂/Δ of the dynamic model.

    Returns a dict: step data and wall time [s]; times ``t`` and kinetic energies
    ``ke`` (n_out + 1); ``ke_lowpass`` (the energy a ``n_coarse``³ grid holds, if
    given) and ``ke_lowpass_by_n`` for each of ``lowpass_sizes``; with ``spectra``
    the shell spectra at outputs 0, n_out/2 and n_out; the peak dissipation
    ε = −dE/dt, its time and k_max η = (n/2)(ν³/ε)^¼; for 'dynamic' the volume-mean
    ``cs_mean`` = sqrt(⟨C²⟩) and the global least-squares ``cs_global`` per output.
    """
    h = L / n
    faces = sample_faces(coeff, n)
    dt_cfl = 0.25 * h / max(np.abs(f).max() for f in faces)
    dt_diff = 0.05 * h * h / nu  # AB2 halves the explicit diffusion limit
    n_steps = int(np.ceil(t_end / min(dt_cfl, dt_diff) / n_out)) * n_out
    dt = t_end / n_steps
    params = periodic_box(
        (n,) * 3, h, nu=nu, dt=dt, model=model, advection=advection, time_scheme=time_scheme
    )
    if ratio != 2.0:
        cfg = dataclasses.replace(params.config, test_filter_ratio=ratio)
        params = dataclasses.replace(params, config=cfg)
    cfg = params.config
    ones = jnp.ones(cfg.shape)
    u0, _ = _pressure.project(cfg, tuple(jnp.asarray(f) for f in faces), ones, ones, dt)
    state = init_state(params, u0)
    times, energy, cs_mean, cs_global = [0.0], [kinetic_energy(state.u)], [], []
    lowpass = [lowpass_energy(state.u, n_coarse)] if n_coarse else []
    by_n = {str(m): [lowpass_energy(state.u, m)] for m in lowpass_sizes}
    spec = {"0": shell_spectrum(state.u)} if spectra else {}
    t0 = time.perf_counter()
    for k_out in range(n_out):
        state = advance_jit(params, state, n_steps // n_out)
        times.append(float(state.t))
        energy.append(kinetic_energy(state.u))
        if n_coarse:
            lowpass.append(lowpass_energy(state.u, n_coarse))
        for m in lowpass_sizes:
            by_n[str(m)].append(lowpass_energy(state.u, m))
        if spectra and (k_out + 1) in (n_out // 2, n_out):
            spec[str(k_out + 1)] = shell_spectrum(state.u)
        if model == "dynamic":
            c2, _ = _les.lilly_coefficient(cfg, state.u)
            cs_mean.append(float(np.sqrt(max(float(jnp.mean(c2)), 0.0))))
            cs_global.append(global_lilly_cs(cfg, state.u))
    wall = time.perf_counter() - t0
    eps = -np.gradient(np.asarray(energy), np.asarray(times))
    eta = (nu**3 / eps.max()) ** 0.25
    return {
        "n": n,
        "model": model,
        "advection": advection,
        "time_scheme": time_scheme,
        "dt": dt,
        "steps": n_steps,
        "wall_s": wall,
        "t": times,
        "ke": energy,
        "ke_lowpass": lowpass,
        "ke_lowpass_by_n": by_n,
        "spectra": spec,  # output index (of n_out) -> E(k), k = 1 … n/2
        "eps_max": float(eps.max()),
        "t_eps_max": float(times[int(eps.argmax())]),
        "kmax_eta": float(n / 2 * eta),
        "cs_mean": cs_mean,
        "cs_global": cs_global,
    }


def global_lilly_cs(cfg, u):
    """C_s from volume sums of L_ij M_ij and M_ij M_ij (Lilly with global averaging)."""
    f = lambda q: _les.filter_2delta(cfg, q)  # noqa: E731
    uc = st.cell_velocity(cfg, u)
    sd = st.center_strain(cfg, u)
    s = {k: sd[k] for k in _les._PAIRS}
    sn = st.strain_norm(s)
    sh = {k: f(v) for k, v in s.items()}
    shn = st.strain_norm(sh)
    uh = [f(c) for c in uc]
    lm = mm = 0.0
    ll = {k: f(uc[k[0]] * uc[k[1]]) - uh[k[0]] * uh[k[1]] for k in _les._PAIRS}
    tr = (ll[(0, 0)] + ll[(1, 1)] + ll[(2, 2)]) / 3
    for (i, j), w in zip(_les._PAIRS, _les._WEIGHTS, strict=True):
        lij = ll[(i, j)] - (tr if i == j else 0.0)
        a2 = cfg.test_filter_ratio**2
        mij = 2 * cfg.spacing**2 * (f(sn * s[(i, j)]) - a2 * shn * sh[(i, j)])
        lm = lm + w * float(jnp.sum(lij * mij))
        mm = mm + w * float(jnp.sum(mij * mij))
    return float(np.sqrt(max(lm, 0.0) / mm))


def rms_deviation(run, ref, key="ke"):
    """RMS over ``ref``'s times of ``run``'s energy (interpolated) / ``ref[key]`` − 1."""
    e = np.interp(ref["t"], run["t"], run["ke"])
    return float(np.sqrt(np.mean((e / np.asarray(ref[key]) - 1) ** 2)))


def decay_summary(runs):
    """The comparison of ``runs`` {'les', 'nomodel', 'fine'} (each from :func:`simulate`).

    Returns the RMS relative deviations of the LES and no-model energies from the fine
    run's energy and from its low-pass energy (``ke_lowpass``, the part the coarse grid
    holds), the means of ``cs_mean`` and ``cs_global`` over the LES run's second half,
    the fine run's low-pass fraction and k_max η, and the final energies.
    """
    return {
        "les_rms_dev_from_fine": rms_deviation(runs["les"], runs["fine"]),
        "nomodel_rms_dev_from_fine": rms_deviation(runs["nomodel"], runs["fine"]),
        # against the part of the fine field the coarse grid can represent
        "les_rms_dev_from_fine_lowpass": rms_deviation(runs["les"], runs["fine"], "ke_lowpass"),
        "nomodel_rms_dev_from_fine_lowpass": rms_deviation(
            runs["nomodel"], runs["fine"], "ke_lowpass"
        ),
        "cs_mean_second_half": float(
            np.mean(runs["les"]["cs_mean"][len(runs["les"]["cs_mean"]) // 2 :])
        ),
        "cs_global_second_half": float(
            np.mean(runs["les"]["cs_global"][len(runs["les"]["cs_global"]) // 2 :])
        ),
        "fine_lowpass_fraction_end": runs["fine"]["ke_lowpass"][-1] / runs["fine"]["ke"][-1],
        "fine_kmax_eta": runs["fine"].get("kmax_eta"),
        "les_ke_end": runs["les"]["ke"][-1],
        "nomodel_ke_end": runs["nomodel"]["ke"][-1],
        "fine_ke_end": runs["fine"]["ke"][-1],
        "fine_lowpass_end": runs["fine"]["ke_lowpass"][-1],
    }
