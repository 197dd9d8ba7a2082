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

The runs and their comparison are :mod:`jaxdpi.cfd.turbulence`.

Usage: python experiments/gas_decaying_turbulence.py [--fine 64] [--coarse 16] [--t-end 2]
       [--nu 0.01] [--k0 3] [--lowpass 16 32] [--only-fine] [--reuse OLD.json]
"""

from __future__ import annotations

import argparse
import json
import os

from jaxdpi.cfd.turbulence import decay_summary, random_modes, simulate

RESULTS = os.path.join(os.path.dirname(__file__), "results")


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
    comparison = decay_summary(runs)
    # the file's key order as before: six comparisons, the grid sizes, the rest
    summary = {
        **{k: comparison[k] for k in list(comparison)[:6]},
        "coarse": args.coarse,
        "fine": args.fine,
        **{k: comparison[k] for k in list(comparison)[6:]},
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
