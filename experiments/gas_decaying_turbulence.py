"""Decaying isotropic turbulence: dynamic coefficient and coarse-LES energy decay.

A periodic box of side 2π holds a random solenoidal field with the spectrum
E(k) ∝ k⁴ exp(−2 (k/k0)²) (k0 = 3, u_rms = 1). The same Fourier modes start
three runs through the same ``step`` function:

* ``fine``   64³, no model — the resolved reference (k_max η ≈ 1 at t = 0);
* ``les``    16³ (``--coarse``), dynamic Germano–Lilly;
* ``nomodel`` the same coarse grid, no model.

All runs use central advection with Adams–Bashforth 2 (the van Leer limiter
alone dissipates as much as the model on coarse grids) unless ``--advection`` /
``--time-scheme`` say otherwise for the coarse runs (the fine reference is
always central + AB2; the step is the same rule for every scheme). Recorded
runs: 16³ and 32³ (results/gas_decaying_turbulence_{16,32}.json); at
ν = 0.004 with 96³ and 128³ references started from the same 128³ field
(results/gas_decaying_turbulence_nu004_*.json, GAS_VALIDATION_NOTES.md).

Recorded (``--out``, default experiments/results/gas_decaying_turbulence.json): kinetic energy
histories, their RMS relative deviation from the fine run, and the dynamic
coefficient C_s = sqrt(⟨C²⟩) (volume mean of the local C²) and the global
least-squares C_s = sqrt(ΣLM/ΣMM) over the LES run. Reference for the
expected range C_s ≈ 0.1–0.25: Germano et al. 1991, Lilly 1992, Pope,
*Turbulent Flows* (2000) §13.4.

The fine run also records the low-pass energy for every size in
``--lowpass`` (default: the coarse size), its shell-averaged spectrum E(k) at
t = 0, t_end/2 and t_end, and its resolution k_max η with k_max = n/2 and
η = (ν³/ε)^¼ at the largest ε = −dE/dt of the run, so one expensive
reference (e.g. 128³ with ``--only-fine``) serves several coarse grids
through ``--reuse``.

Usage: python experiments/gas_decaying_turbulence.py [--fine 64] [--coarse 16] [--t-end 2]
       [--nu 0.01] [--k0 3] [--lowpass 16 32] [--only-fine] [--reuse OLD.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time

import jax.numpy as jnp
import numpy as np

import jaxdpi  # noqa: F401
from jaxdpi import cfd
from jaxdpi.cfd import _les, _pressure
from jaxdpi.cfd import _staggered as st

L = 2 * np.pi
RESULTS = os.path.join(os.path.dirname(__file__), "results")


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
    h = L / n
    faces = sample_faces(coeff, n)
    dt_cfl = 0.25 * h / max(np.abs(f).max() for f in faces)
    dt_diff = 0.05 * h * h / nu  # AB2 halves the explicit diffusion limit
    n_steps = int(np.ceil(t_end / min(dt_cfl, dt_diff) / n_out)) * n_out
    dt = t_end / n_steps
    params = cfd.periodic_box(
        (n,) * 3, h, nu=nu, dt=dt, model=model, advection=advection, time_scheme=time_scheme
    )
    if ratio != 2.0:
        cfg = dataclasses.replace(params.config, test_filter_ratio=ratio)
        params = dataclasses.replace(params, config=cfg)
    cfg = params.config
    ones = jnp.ones(cfg.shape)
    u0, _ = _pressure.project(cfg, tuple(jnp.asarray(f) for f in faces), ones, ones, dt)
    state = cfd.init_state(params, u0)
    times, energy, cs_mean, cs_global = [0.0], [kinetic_energy(state.u)], [], []
    lowpass = [lowpass_energy(state.u, n_coarse)] if n_coarse else []
    by_n = {str(m): [lowpass_energy(state.u, m)] for m in lowpass_sizes}
    spec = {"0": shell_spectrum(state.u)} if spectra else {}
    t0 = time.perf_counter()
    for k_out in range(n_out):
        state = cfd.advance_jit(params, state, n_steps // n_out)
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
            cs_global.append(_global_cs(cfg, state.u))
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


def _global_cs(cfg, u):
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
    e = np.interp(ref["t"], run["t"], run["ke"])
    return float(np.sqrt(np.mean((e / np.asarray(ref[key]) - 1) ** 2)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fine", type=int, default=64)
    ap.add_argument("--coarse", type=int, default=16)
    ap.add_argument("--nu", type=float, default=0.01)
    ap.add_argument("--k0", type=float, default=3.0, help="peak wavenumber of the initial spectrum")
    ap.add_argument(
        "--lowpass",
        type=int,
        nargs="*",
        default=None,
        help="coarse sizes whose low-pass energy the fine run records (default: --coarse)",
    )
    ap.add_argument(
        "--modes",
        type=int,
        default=None,
        help="grid size on which the random initial modes are drawn (default --fine); "
        "e.g. --fine 96 --modes 128 starts from the 128³ reference's field",
    )
    ap.add_argument(
        "--only-fine", action="store_true", help="run only the fine reference and save it"
    )
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--out", default=os.path.join(RESULTS, "gas_decaying_turbulence.json"))
    ap.add_argument(
        "--test-filter-ratio",
        type=float,
        default=2.0,
        help="Δ̂/Δ in the dynamic model's M_ij (sensitivity study; default 2)",
    )
    ap.add_argument(
        "--skip-fine",
        action="store_true",
        help="run only the coarse runs and save them (combine later with --reuse)",
    )
    ap.add_argument(
        "--reuse",
        nargs="+",
        default=(),
        help="earlier outputs (same --nu/--t-end/--k0/--modes) to take runs from: the "
        "'fine' run (same --fine, holding the low-pass energy of --coarse) and the "
        "'nomodel' run of the same --coarse; neither depends on the model settings, so "
        "only the LES run is recomputed (unless --reuse-les)",
    )
    ap.add_argument(
        "--reuse-les",
        action="store_true",
        help="also take the 'les' run (same --coarse and --test-filter-ratio) from --reuse",
    )
    ap.add_argument(
        "--advection",
        default="central",
        choices=["central", "van_leer"],
        help="advection scheme of the coarse runs (the reference is always central + AB2)",
    )
    ap.add_argument(
        "--time-scheme",
        default="ab2",
        choices=["ab2", "euler"],
        help="time scheme of the coarse runs",
    )
    args = ap.parse_args(argv)
    scheme = (args.advection, args.time_scheme)
    lowpass_sizes = sorted(set(args.lowpass or []) | {args.coarse})
    modes = args.modes or args.fine
    coeff = random_modes(modes, k0=args.k0)
    runs = {}
    for path in args.reuse:
        with open(path) as f:
            old = json.load(f)
        s_old = old["summary"]
        assert s_old["nu"] == args.nu and s_old["t_end"] == args.t_end, s_old
        assert s_old.get("k0", 3.0) == args.k0, s_old
        assert s_old.get("modes", s_old.get("fine", args.fine)) == modes, (s_old, modes)
        old_runs = old["runs"]
        if "fine" in old_runs and old_runs["fine"]["n"] == args.fine:
            fine = dict(old_runs["fine"])
            if str(args.coarse) in fine.get("ke_lowpass_by_n", {}):
                fine["ke_lowpass"] = fine["ke_lowpass_by_n"][str(args.coarse)]
            else:  # older files: ke_lowpass holds their own --coarse
                assert old_runs["nomodel"]["n"] == args.coarse, "fine run lacks this low-pass"
            runs["fine"] = fine

        def same_scheme(run):  # files before the scheme options hold central + AB2 runs
            return (run.get("advection", "central"), run.get("time_scheme", "ab2")) == scheme

        nomodel = old_runs.get("nomodel")
        if nomodel and nomodel["n"] == args.coarse and same_scheme(nomodel):
            runs["nomodel"] = nomodel
        les = old_runs.get("les")
        if args.reuse_les and les and les["n"] == args.coarse and same_scheme(les):
            assert s_old.get("test_filter_ratio", 2.0) == args.test_filter_ratio, s_old
            runs["les"] = old_runs["les"]
    todo = [("fine", args.fine, "none")]
    if not args.only_fine:
        todo = [("les", args.coarse, "dynamic"), ("nomodel", args.coarse, "none")] + todo
    if args.skip_fine:
        todo = todo[:-1]
    for name, n, model in todo:
        if name in runs:
            continue
        fine = name == "fine"
        runs[name] = simulate(
            n,
            model,
            coeff,
            args.nu,
            args.t_end,
            n_coarse=args.coarse if fine else None,
            ratio=args.test_filter_ratio,
            lowpass_sizes=lowpass_sizes if fine else (),
            spectra=fine,
            **({} if fine else {"advection": args.advection, "time_scheme": args.time_scheme}),
        )
        print(
            f"{name}: {n}^3 {model}, {runs[name]['steps']} steps, {runs[name]['wall_s']:.1f} s, "
            f"KE {runs[name]['ke'][0]:.4f} -> {runs[name]['ke'][-1]:.4f}, "
            f"k_max eta {runs[name]['kmax_eta']:.3f}",
            flush=True,
        )
    if args.only_fine or args.skip_fine:
        summary = {
            "nu": args.nu,
            "t_end": args.t_end,
            "k0": args.k0,
            "fine": args.fine,
            "modes": modes,
            "coarse": args.coarse,
            "test_filter_ratio": args.test_filter_ratio,
        }
        _save(args.out, summary, runs)
        return summary
    summary = {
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
        "coarse": args.coarse,
        "fine": args.fine,
        "fine_lowpass_fraction_end": runs["fine"]["ke_lowpass"][-1] / runs["fine"]["ke"][-1],
        "fine_kmax_eta": runs["fine"].get("kmax_eta"),
        "les_ke_end": runs["les"]["ke"][-1],
        "nomodel_ke_end": runs["nomodel"]["ke"][-1],
        "fine_ke_end": runs["fine"]["ke"][-1],
        "fine_lowpass_end": runs["fine"]["ke_lowpass"][-1],
        "nu": args.nu,
        "t_end": args.t_end,
        "k0": args.k0,
        "modes": modes,
        "test_filter_ratio": args.test_filter_ratio,
        "advection": args.advection,
        "time_scheme": args.time_scheme,
    }
    print(json.dumps(summary, indent=2))
    _save(args.out, summary, runs)
    return summary


def _save(path, summary, runs):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump({"summary": summary, "runs": runs}, f, indent=1)
    os.replace(tmp, path)


if __name__ == "__main__":
    main()
