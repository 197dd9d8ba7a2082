"""``jaxdpi gas``: the inhalation flow through the screen-haler.

Example::

    jaxdpi gas --spacing 0.5e-3 --time 2e-3 --flow-lpm 70 --out gas_run

writes ``gas_run/gas_0000.h5`` … (velocity, pressure, ν_t, ε), ``gas.xdmf``
(open it in ParaView), ``midplane_speed.png`` and ``summary.json``, and after
every snapshot ``checkpoint.json`` + ``checkpoint.<digest>.eqx`` (the whole solver state,
:mod:`jaxdpi.io.checkpoint`; nothing in it is executed when read). A run that was
interrupted continues from its last checkpoint with the same command plus
``--resume``; the result is the same, bit for bit, as an uninterrupted run.
Without ``--resume`` a folder that already holds a run is refused, so nothing
is overwritten.
"""

from __future__ import annotations

import argparse
import json
import os
import sys


def schema():
    """The ``[gas]`` configuration schema (``--config FILE.toml``; flags override it)."""
    from jaxdpi.cli.config import Key

    return {
        "gas": {
            "spacing": Key(0.5e-3, float, "m", "cell size (paper: 0.2e-3)", gt=0),
            "flow_lpm": Key(None, float | None, "L/min", "peak flow reached at t_ramp (70)", gt=0),
            "ramp_rate": Key(
                None,
                float | None,
                "m/s^2",
                "inlet ramp rate (paper: 150, 75); plateau 70 L/min",
                gt=0,
            ),
            "t_ramp": Key(0.2, float, "s", "ramp duration", gt=0),
            "time": Key(2e-3, float, "s", "physical time to simulate", gt=0),
            "start_time": Key(0.0, float, "s", "clock at the start (0.2: on the plateau)", ge=0),
            "dt": Key(None, float | None, "s", "time step (default 0.9 x the safe step)", gt=0),
            "model": Key(
                "dynamic", str, "", "sub-grid model", choices=("dynamic", "smagorinsky", "none")
            ),
            "snapshots": Key(4, int, "", "HDF5 snapshots (one per chunk)", ge=1),
            **scheme_keys(),
        }
    }


def scheme_keys() -> dict:
    """The gas scheme's schema keys, shared by ``[gas]`` of ``jaxdpi gas`` and ``jaxdpi
    inhaler`` (defaults: the LES scheme chosen in issue 13, central + AB2)."""
    from jaxdpi.cli.config import Key

    return {
        "advection": Key(
            "central",
            str,
            "",
            "advection scheme (van_leer: limited, numerically dissipative, longer step)",
            choices=("central", "van_leer"),
        ),
        "time_scheme": Key(
            "ab2", str, "", "time scheme of the explicit terms", choices=("ab2", "euler")
        ),
    }


def add_parser(subparsers):
    p = subparsers.add_parser(
        "gas",
        help="run the gas-phase LES through the screen-haler",
        description="Gas-phase LES of the inhalation through the screen-haler "
        "(inlet ramp, HDF5/XDMF snapshots, mid-plane figure). Settings come from the "
        "defaults, then --config FILE.toml ([gas] table), then the flags.",
        epilog="`jaxdpi gas --print-config` prints every setting with its unit and range; "
        "examples/gas.toml is a short run.",
    )
    keep = argparse.SUPPRESS  # an absent flag leaves the config's value
    p.add_argument("--config", metavar="FILE.toml", help="TOML configuration ([gas] table)")
    p.add_argument("--print-config", action="store_true", help="print the settings and exit")
    p.add_argument(
        "--spacing", type=float, default=keep, help="cell size [m] (0.5e-3; paper 0.2e-3)"
    )
    flow = p.add_mutually_exclusive_group()
    flow.add_argument(
        "--flow-lpm", type=float, default=keep, help="peak flow [L/min] reached at --t-ramp (70)"
    )
    flow.add_argument(
        "--ramp-rate",
        type=float,
        default=keep,
        help="inlet ramp rate [m/s^2] (paper: 150, 75); plateau at 70 L/min",
    )
    p.add_argument("--t-ramp", type=float, default=keep, help="ramp duration [s] (0.2)")
    p.add_argument("--time", type=float, default=keep, help="physical time to simulate [s] (2e-3)")
    p.add_argument(
        "--start-time",
        type=float,
        default=keep,
        help="clock at the start [s] (0; 0.2 starts on the plateau)",
    )
    p.add_argument("--dt", type=float, default=keep, help="time step [s] (default 0.9 x safe)")
    p.add_argument("--model", choices=["dynamic", "smagorinsky", "none"], default=keep)
    p.add_argument("--snapshots", type=int, default=keep, help="number of HDF5 snapshots (4)")
    p.add_argument(
        "--advection",
        choices=["central", "van_leer"],
        default=keep,
        help="advection scheme (central; van_leer is limited and numerically dissipative)",
    )
    p.add_argument(
        "--time-scheme", choices=["ab2", "euler"], default=keep, help="time scheme (ab2)"
    )
    p.add_argument("--out", default="gas_out", help="output directory")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its checkpoint (same settings required)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or per-chunk lines")
    return p


def resolve_settings(args) -> dict:
    """The run settings: defaults, then ``--config``, then the flags given (all checked)."""
    from jaxdpi.cli import config

    sch = schema()
    cfg = config.load(args.config, sch)
    given = {k: getattr(args, k) for k in RUN_SETTINGS if hasattr(args, k)}
    config.check({"gas": given}, sch, source="command line")
    cfg["gas"].update(given)
    return {k: cfg["gas"].get(k) for k in RUN_SETTINGS}


CHECKPOINT = "checkpoint.json"
LEGACY_CHECKPOINT = "checkpoint.pkl"
# The arguments that define a run; a resumed run must repeat them.
RUN_SETTINGS = (
    "spacing",
    "flow_lpm",
    "ramp_rate",
    "t_ramp",
    "time",
    "start_time",
    "dt",
    "model",
    "snapshots",
    "advection",
    "time_scheme",
)


def _run_settings(args) -> dict:
    return {k: getattr(args, k) for k in RUN_SETTINGS}


def _checkpoint(args):
    from jaxdpi.runner import Checkpoint

    return Checkpoint(os.path.join(args.out, CHECKPOINT), kind="gas", settings=_run_settings(args))


def _check_resume(args, ck) -> bool:
    """Whether to resume; raises ValueError (naming the option) if ``--out`` holds a run
    and ``--resume`` is not given, if the saved settings differ, or for a pickle."""
    from jaxdpi.io.checkpoint import CheckpointError, SettingsDiffer

    if os.path.exists(os.path.join(args.out, LEGACY_CHECKPOINT)):
        raise ValueError(
            f"--out={args.out!r} holds {LEGACY_CHECKPOINT}, a pickle checkpoint of jaxdpi 0.1; "
            "pickles can run code when read, so they are no longer loaded: choose another --out"
        )
    if not ck.exists():
        if not args.resume and os.path.isdir(args.out) and os.listdir(args.out):
            raise ValueError(
                f"--out={args.out!r} is not empty and holds no checkpoint; choose another --out"
            )
        if args.resume:
            print(f"[gas] no {CHECKPOINT} in {args.out}: starting from the beginning")
        return False
    if not args.resume:
        raise ValueError(
            f"--out={args.out!r} already holds a run ({CHECKPOINT}); pass --resume to "
            "continue it, or choose another --out"
        )
    try:
        ck.header()
    except SettingsDiffer as exc:
        text = ", ".join(
            f"--{k.replace('_', '-')}={w!r} (run: {s!r})" for k, (w, s) in exc.differ.items()
        )
        raise ValueError(f"--resume: settings differ from the run in {args.out}: {text}") from None
    except CheckpointError as exc:
        raise ValueError(f"--resume: {exc}") from None
    return True


def main(args) -> int:
    import equinox as eqx
    import jax.numpy as jnp

    import jaxdpi  # noqa: F401  (x64)
    from jaxdpi.cfd import _diagnostics, _run, figures, init_state, screen_haler
    from jaxdpi.cli import config
    from jaxdpi.io import hdf5_fields, xdmf_fields
    from jaxdpi.io.atomic import atomic_write_text
    from jaxdpi.runner import Progress, drive

    settings = resolve_settings(args)  # ConfigError names the key; nothing written yet
    if args.print_config:
        sys.stdout.write(
            config.to_toml({"gas": settings}, schema(), title="jaxdpi gas settings (TOML)")
        )
        return 0
    for k, v in settings.items():
        setattr(args, k, v)
    try:
        params = screen_haler(
            args.spacing,
            peak_flow_lpm=args.flow_lpm,
            ramp_rate=args.ramp_rate,
            t_ramp=args.t_ramp,
            dt=args.dt,
            model=args.model,
            advection=args.advection,
            time_scheme=args.time_scheme,
        )
        if args.time <= 0:
            raise ValueError(f"--time={args.time!r} must be a positive number")
        if args.snapshots < 1:
            raise ValueError(f"--snapshots={args.snapshots!r} must be >= 1")
        ck = _checkpoint(args)
        resume = _check_resume(args, ck)
    except ValueError as exc:
        print(f"jaxdpi gas: error: {exc}", file=sys.stderr)
        return 2
    quiet = getattr(args, "quiet", False)
    say = (lambda *a: None) if quiet else print
    cfg = params.config
    os.makedirs(args.out, exist_ok=True)
    say(
        f"[gas] grid {cfg.shape} = {cfg.shape[0] * cfg.shape[1] * cfg.shape[2]} cells, "
        f"h = {cfg.spacing * 1e3:.3g} mm, dt = {float(params.dt):.3g} s, model {cfg.model}, "
        f"{cfg.advection} + {cfg.time_scheme}, "
        f"peak inlet {float(params.inlet_peak):.2f} m/s, ramp {float(params.inlet_rate):.1f} m/s^2"
    )
    n_chunks, per_chunk = _run.chunking(params, args.time, args.snapshots)
    state = init_state(params)
    state = eqx.tree_at(lambda s: s.t, state, jnp.asarray(float(args.start_time)))
    if resume:
        state, start_chunk, stats, progress = ck.load(state)  # template: the initial state
        snapshots = [tuple(s) for s in progress["snapshots"]]
        say(
            f"[gas] resuming from {CHECKPOINT}: chunk {start_chunk}/{n_chunks} done, "
            f"t = {1e3 * float(state.t):.3f} ms"
        )
    else:
        snapshots, start_chunk, stats = [], 0, None
    ck.extra = lambda: {"snapshots": snapshots}
    names = {"velocity": 3, "pressure": 1, "nu_t": 1, "eps": 1}
    # every snapshot carries the run's settings, dt as resolved (None means "automatic")
    run_toml = config.to_toml(
        {"gas": {**settings, "dt": float(params.dt)}}, schema(), comments=False
    )
    n_total = n_chunks * per_chunk
    bar = Progress(
        n_total, "[gas]", enabled=not quiet, initial=start_chunk * per_chunk, unit="steps"
    )
    last = {}

    def check(s):
        last["diag"] = _run.check_stable(params, s)

    def on_chunk(k, s):
        diag = last["diag"]
        last["dt_over_stable"] = max(last.get("dt_over_stable", 0.0), diag["dt_over_stable"])
        if not quiet:
            bar.write(
                f"[gas] chunk {k + 1}/{n_chunks}: t = {1e3 * float(s.t):.3f} ms, "
                f"{(k + 1) * per_chunk}/{n_total} steps, max|u| = {diag['max_speed']:.2f} m/s, "
                f"Courant {_run.courant(params, diag):.2f}, "
                f"dt/stable {diag['dt_over_stable']:.2f}, "
                f"dp = {diag.get('dp', float('nan')):.1f} Pa, "
                f"{run_stats.last_s / per_chunk:.3g} s/step"
            )
        warning = _run.stability_warning(params, diag)
        if warning and not last.get("warned"):
            print(f"[gas] {warning}", file=sys.stderr)  # once per run, even with --quiet
            last["warned"] = True
        name = f"gas_{len(snapshots):04d}.h5"
        fields = _diagnostics.cell_fields(params, s)
        hdf5_fields.write_snapshot(
            os.path.join(args.out, name),
            {k: fields[k] for k in names},
            time=float(s.t),
            spacing=cfg.spacing,
            origin=cfg.origin,
            shape=cfg.shape,
            config_toml=run_toml,
        )
        snapshots.append((float(s.t), name))
        xdmf_fields.write_xdmf(
            os.path.join(args.out, "gas.xdmf"),
            snapshots,
            shape=cfg.shape,
            spacing=cfg.spacing,
            origin=cfg.origin,
            fields=names,
        )

    from jaxdpi.runner import RunStats

    run_stats = stats if stats is not None else RunStats()
    state = drive(
        _run.chunk_fn(params, per_chunk),
        state,
        n_chunks=n_chunks,
        start_chunk=start_chunk,
        check=check,
        on_chunk=on_chunk,
        checkpoint=ck,  # after the snapshot: a checkpoint names only files on disk
        progress=bar,
        measure=lambda k, s: k * per_chunk,
        label="gas",
        quiet=quiet,
        stats=run_stats,
    )
    per_chunk_s, excludes_compile = run_stats.seconds_per_chunk()
    s_per_step = per_chunk_s / per_chunk
    figures.midplane_speed(params, state, os.path.join(args.out, "midplane_speed.png"))
    diag = _diagnostics.inlet_outlet(params, state)
    summary = {
        "shape": list(cfg.shape),
        "spacing_m": cfg.spacing,
        "dt_s": float(params.dt),
        "t_end_s": float(state.t),
        "steps": int(state.n),
        "model": cfg.model,
        "advection": cfg.advection,
        "time_scheme": cfg.time_scheme,
        "seconds_per_step": s_per_step,
        "seconds_per_step_excludes_compile": excludes_compile,
        # the largest dt / stable step at the measured peak over the run's chunks
        "max_dt_over_stable": last.get("dt_over_stable"),
        **diag,
    }
    atomic_write_text(os.path.join(args.out, "summary.json"), json.dumps(summary, indent=2))
    timing = "compile excluded" if excludes_compile else "one chunk, compile included"
    say(
        f"[gas] done: dp inlet-outlet = {diag.get('dp', float('nan')):.1f} Pa, "
        f"q_out/q_in = {diag['q_out'] / max(diag['q_in'], 1e-300):.4f}, "
        f"{s_per_step:.3g} s/step ({timing}); output in {args.out}"
    )
    return 0
