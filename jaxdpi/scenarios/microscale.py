"""The microscale sweep (paper Fig. 4): configuration, batched runs, HDF5 output.

A sweep is (test types) x (coarsening factors) x (seeds) x (normal speeds). Each
(test type, factor) is one *point* of the results file: its seeds x speeds run as one
batched DEM call (different factors have different particle counts, so they cannot
share a batch). Finished points are skipped when a sweep is resumed; a point's impacts
run on :func:`jaxdpi.runner.drive` with a checkpoint of the whole batch after every
stopping-rule check (``OUT/checkpoints/<point>.json`` and its leaves), so a point
interrupted half-way resumes from its last check, bit for bit, and its checkpoint is
removed once the point is in ``results.h5``. Formation is not checkpointed: it is
deterministic per seed and is redone on resume (the checkpoint holds a digest of the
impact start and refuses a different one).

Configuration (TOML; every key optional, defaults = :data:`DEFAULT`; the schema with
units and ranges, checked before anything is written, is
:func:`jaxdpi.cli.microscale.schema`, printed by ``jaxdpi microscale --print-config``)::

    [agglomerate]   carrier_diameter, api_diameter (m), n_api, density_carrier,
                    density_api (kg/m^3), method = "representative" | "parcel"
    [sweep]         tests = ["wall_90", "wall_45", "agglomerate_90", "agglomerate_45"],
                    factors = [1, 10], speeds = [...] (m/s, normal), seeds = 3 or [..]
    [params]        any DEMParams.create keyword (hamaker, s_min, young, ...)
    [impact]        any ImpactSpec field but target/angle_deg (dt, max_time, ...)
    [formation]     insert_gap = [lo, hi] (m), damping_rate (1/s), damping_time (s)
    [output]        frames = false (store final particle frames + XDMF sidecars)
"""

from __future__ import annotations

import copy
import dataclasses
import os
import platform
import time

import numpy as np

from jaxdpi.dem import DEMParams
from jaxdpi.io.hdf5_results import ResultsFile, check_writable
from jaxdpi.io.xdmf_particles import write_xdmf
from jaxdpi.metrics import check_cutoff
from jaxdpi.runner import Checkpoint, Interrupted
from jaxdpi.runner.resume import earlier_wall_s
from jaxdpi.scenarios.agglomerate import AgglomerateSpec, form_agglomerates
from jaxdpi.scenarios.impact import PAIR_SEED_OFFSET, ImpactSpec, check_speeds, run_impacts

TEST_TYPES = {
    "wall_90": ("wall", 90.0),
    "wall_45": ("wall", 45.0),
    "agglomerate_90": ("agglomerate", 90.0),
    "agglomerate_45": ("agglomerate", 45.0),
}

# Default: finishes in about 5 min on a quiet 2-core CPU (4 min 43 s measured; README).
DEFAULT = {
    "agglomerate": {"n_api": 130, "method": "representative"},
    "sweep": {
        "tests": ["wall_90", "wall_45"],
        "factors": [1, 10],
        "speeds": [0.25, 0.5, 1.0],
        "seeds": 3,
    },
    "params": {"hamaker": 1e-19},
    "impact": {},
    "formation": {},
    "output": {"frames": False},
}

QUICK = {
    "agglomerate": {"n_api": 130, "method": "representative"},
    "sweep": {"tests": ["wall_90"], "factors": [13], "speeds": [0.3, 1.0], "seeds": 2},
    "params": {"hamaker": 1e-19},
    "impact": {"check_every": 5e-6, "min_after_contact": 10e-6, "max_time": 100e-6},
    "formation": {},
    "output": {"frames": False},
}


def merge(base: dict, override: dict) -> dict:
    """Section-wise merge of two configuration dicts (override wins)."""
    out = copy.deepcopy(base)
    for section, values in override.items():
        if not isinstance(values, dict):
            raise ValueError(f"configuration: [{section}] must be a table")
        out.setdefault(section, {}).update(values)
    return out


def to_toml(cfg: dict) -> str:
    """Plain TOML text of a configuration (tables of scalars and lists)."""

    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = []
    for section in sorted(cfg):
        lines.append(f"[{section}]")
        for key in sorted(cfg[section]):
            lines.append(f"{key} = {value(cfg[section][key])}")
        lines.append("")
    return "\n".join(lines)


class Plan:
    """A validated sweep: specs, impact settings, params, seeds and speeds."""

    def __init__(self, cfg: dict):
        self.cfg = cfg
        sw = cfg["sweep"]
        unknown = [t for t in sw["tests"] if t not in TEST_TYPES]
        if unknown or not sw["tests"]:
            raise ValueError(
                f"sweep.tests: unknown test type(s) {unknown}; choose from {sorted(TEST_TYPES)}"
            )
        self.tests = list(sw["tests"])
        self.speeds = check_speeds(sw["speeds"])
        seeds = sw["seeds"]
        self.seeds = np.arange(int(seeds)) if np.ndim(seeds) == 0 else np.asarray(seeds, int)
        if self.seeds.size == 0:
            raise ValueError("sweep.seeds must be >= 1 (or a non-empty list)")
        agg = dict(cfg["agglomerate"])
        self.specs = [AgglomerateSpec(**agg, factor=f) for f in sw["factors"]]  # checks factors
        self.params = DEMParams.create(**cfg["params"])
        imp = dict(cfg["impact"])
        if "cutoff" in imp:
            check_cutoff(imp["cutoff"])
        for bad in ("target", "angle_deg"):
            if bad in imp:
                raise ValueError(f"impact.{bad} is set by sweep.tests, not in [impact]")
        self.impact = imp
        self.formation = dict(cfg["formation"])
        self.frames = bool(cfg["output"].get("frames", False))

    def points(self):
        """[(point name, test name, AgglomerateSpec, ImpactSpec)] in run order."""
        out = []
        for spec in self.specs:
            for test in self.tests:
                target, angle = TEST_TYPES[test]
                imp = ImpactSpec(target=target, angle_deg=angle, **self.impact)
                out.append((f"{test}_N{spec.factor}_{spec.method}", test, spec, imp))
        return out


def _formation_kwargs(plan: Plan):
    kw = dict(plan.formation)
    if "insert_gap" in kw:
        kw["insert_gap"] = tuple(kw["insert_gap"])
    return kw


def run_sweep(cfg: dict, out_dir, progress=True, log=print) -> dict:
    """Run (or resume) a sweep, writing ``out_dir/results.h5``; returns a summary.

    Returns:
        {point: {'speed': (V,), 'df_mean', 'df_std', 'fpf_mean', 'fpf_std': (V,),
        'settled': fraction, 'wall_time_s', 'skipped': bool}}.
    """
    plan = Plan(cfg)  # validates before anything is written
    out_dir = check_writable(out_dir)
    results = ResultsFile(out_dir / "results.h5", to_toml(cfg), plan.params)
    done = results.finished()
    formed_cache = {}
    summary = {}
    points = plan.points()
    for k, (name, test, spec, imp) in enumerate(points):
        ck = _point_checkpoint(out_dir, name)
        if name in done:
            ck.remove()  # left by a run stopped between storing the point and removing it
            _remove_if_empty(out_dir / "checkpoints")
            log(f"[{k + 1}/{len(points)}] {name}: finished earlier, skipped")
            summary[name] = dict(_summarise_file(results.path, name), skipped=True)
            continue
        t0 = time.perf_counter()
        fk = (spec, "a")
        if fk not in formed_cache:
            formed_cache[fk] = form_agglomerates(
                spec, plan.seeds, plan.params, **_formation_kwargs(plan)
            )
        formed_a = formed_cache[fk]
        api_b = None
        if imp.target == "agglomerate":
            kb = (spec, "b")
            if kb not in formed_cache:
                formed_cache[kb] = form_agglomerates(
                    spec, plan.seeds + PAIR_SEED_OFFSET, plan.params, **_formation_kwargs(plan)
                )
            api_b = formed_cache[kb].api_positions
        earlier = earlier_wall_s(ck.path, "impact")
        if earlier is not None:
            log(f"[{k + 1}/{len(points)}] {name}: resuming from {ck.path}")
        try:
            r = run_impacts(
                spec,
                imp,
                formed_a.api_positions,
                plan.speeds,
                plan.params,
                api_b=api_b,
                progress=progress,
                keep_positions=plan.frames,
                label=f"[{k + 1}/{len(points)}] {name}",
                checkpoint=ck.path,
            )
        except Interrupted as exc:
            exc.detail = f"{name}: {exc.detail}"
            raise
        wall = time.perf_counter() - t0 + (earlier or 0.0)
        s, v = plan.seeds.size, plan.speeds.size
        data = {
            "seed": plan.seeds,
            "speed": plan.speeds,
            "df": r.df.reshape(s, v),
            "fpf": r.fpf.reshape(s, v),
            "size_fraction": r.size_fraction.reshape(s, v, -1),
            "n_clusters": r.n_clusters.reshape(s, v),
            "settled": r.settled.reshape(s, v),
            "t_settled": r.t_settled.reshape(s, v),
            "t_end": r.t_end.reshape(s, v),
            "steps": r.steps.reshape(s, v),
            "api_positions": formed_a.api_positions,
        }
        if api_b is not None:
            data["api_positions_b"] = api_b
        attrs = {
            "target": imp.target,
            "angle_deg": imp.angle_deg,
            "factor": spec.factor,
            "method": spec.method,
            "n_sim": spec.n_sim,
            "wall_time_s": wall,
            "test": test,
        }
        attrs.update({f"impact_{f.name}": getattr(imp, f.name) for f in dataclasses.fields(imp)})
        frames = None
        if plan.frames:
            from jaxdpi.scenarios.impact import _impact_simulation  # noqa: F401  (layout only)

            n_body = 1 if imp.target == "wall" else 2
            from jaxdpi.scenarios.agglomerate import agglomerate_particles

            one = agglomerate_particles(spec, formed_a.api_positions[0])
            frames = {
                "x": r.final_x,
                "time": np.asarray(r.t_end),  # each frame is one run's end state
                "radius": np.tile(np.asarray(one.radius), n_body),
                "species": np.tile(np.asarray(one.species), n_body),
            }
        results.write_point(name, data, attrs, frames)
        ck.remove()  # the point is stored: its impact checkpoint is no longer needed
        _remove_if_empty(out_dir / "checkpoints")
        if frames is not None:
            # The frames are the end states of independent runs, not a time series: their
            # simulated end times often coincide (runs that settle at the same check), and
            # ParaView's XDMF reader merges frames of equal Time into one step. So the
            # sidecar's Time stays the frame index (one step per run) and each grid is
            # named after its run; the physical end times are in frames/time (s).
            write_xdmf(
                out_dir / f"{name}.xdmf",
                results.path,
                f"/points/{name}/frames",
                r.final_x.shape[0],
                r.final_x.shape[1],
                names=[f"seed{s}_v{v:g}" for s in plan.seeds for v in plan.speeds],
            )
        summary[name] = dict(_summarise(data), wall_time_s=wall, skipped=False)
        log(f"[{k + 1}/{len(points)}] {name}: done in {wall:.1f} s")
    return summary


def _point_checkpoint(out_dir, name) -> Checkpoint:
    """The impact checkpoint of one point, ``OUT/checkpoints/<point>.json`` (its settings
    are set and checked by :func:`jaxdpi.scenarios.impact.run_impact_members`)."""
    return Checkpoint(out_dir / "checkpoints" / f"{name}.json", kind="impact", settings={})


def _remove_if_empty(folder) -> None:
    try:
        folder.rmdir()
    except OSError:  # absent, or other points' checkpoints are still there
        pass


def _summarise(data):
    df, fpf = np.asarray(data["df"]), np.asarray(data["fpf"])
    return {
        "speed": np.asarray(data["speed"]),
        "df_mean": df.mean(0),
        "df_std": df.std(0),
        "fpf_mean": fpf.mean(0),
        "fpf_std": fpf.std(0),
        "settled": float(np.mean(data["settled"])),
    }


def _summarise_file(path, name):
    from jaxdpi.io.hdf5_results import read_results

    d = read_results(path)[name]
    return dict(_summarise(d), wall_time_s=float(d["attrs"].get("wall_time_s", np.nan)))


def summary_table(summary: dict) -> str:
    """Plain-text table: one row per (point, speed) with DF and FPF mean +- std."""
    rows = [
        f"{'point':<34} {'v_n m/s':>8} {'DF mean':>8} {'DF std':>7} {'FPF mean':>8} {'FPF std':>7} {'settled':>7} {'time s':>7}"
    ]
    for name, s in summary.items():
        for i, v in enumerate(s["speed"]):
            rows.append(
                f"{name:<34} {v:8.3f} {s['df_mean'][i]:8.3f} {s['df_std'][i]:7.3f} "
                f"{s['fpf_mean'][i]:8.3f} {s['fpf_std'][i]:7.3f} {s['settled']:7.2f} {s['wall_time_s']:7.1f}"
            )
    return "\n".join(rows)


def machine_description() -> str:
    """One line: processor, core count, operating system and Python version of this host."""
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, Python {platform.python_version()}"


def fig4_table(results: dict, wall_s: float, command: str, wall_note: str = "") -> str:
    """Markdown report of a sweep (experiments/fig4_microscale.py's ``table.md``).

    ``results``: :func:`jaxdpi.io.hdf5_results.read_results` of a sweep's file (points
    with ``df``, ``fpf``, ``settled`` of shape (seeds, speeds), ``speed`` and the attrs
    ``test`` and ``factor``; keys starting with ``_`` are skipped). ``wall_s`` [s],
    ``command`` and ``wall_note`` go into the header with :func:`machine_description`.

    Returns the text: DF and FPF mean and std over the seeds per point and speed, the
    mean FPF/DF and the settled fraction; then per speed the coarsening difference
    (DF_N − DF_1)/sqrt(std_1² + std_N²) and the angle difference
    (DF_45 − DF_90)/sqrt(std_90² + std_45²), each where both points exist.
    """
    pts = {k: v for k, v in results.items() if not k.startswith("_")}
    lines = [
        f"Command: `{command}`  ",
        f"Machine: {machine_description()}  ",
        f"Wall time: {wall_s:.0f} s{wall_note}",
        "",
    ]
    lines += [
        "| point | v_n (m/s) | DF mean | DF std | FPF mean | FPF std | FPF/DF | settled |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, d in sorted(pts.items()):
        df, fpf = np.asarray(d["df"]), np.asarray(d["fpf"])
        for i, v in enumerate(d["speed"]):
            ratio = fpf[:, i].mean() / df[:, i].mean() if df[:, i].mean() > 0 else float("nan")
            lines.append(
                f"| {name} | {v:.2f} | {df[:, i].mean():.3f} | {df[:, i].std():.3f} | "
                f"{fpf[:, i].mean():.3f} | {fpf[:, i].std():.3f} | {ratio:.2f} | {np.mean(d['settled'][:, i]):.2f} |"
            )
    lines += [
        "",
        "Coarsening: (DF_N - DF_1) / sqrt(std_1^2 + std_N^2) per speed (|z| < 1: within the scatter)",
        "",
    ]
    by = {(d["attrs"]["test"], int(d["attrs"]["factor"])): d for d in pts.values()}
    for (test, factor), d in sorted(by.items()):
        if factor == 1 or (test, 1) not in by:
            continue
        ref = by[(test, 1)]
        z = (d["df"].mean(0) - ref["df"].mean(0)) / np.sqrt(
            d["df"].std(0) ** 2 + ref["df"].std(0) ** 2 + 1e-300
        )
        lines.append(
            f"- {test} N={factor}: "
            + ", ".join(f"v={v:.2f}: {zz:+.2f}" for v, zz in zip(d["speed"], z, strict=True))
        )
    lines += ["", "Angle: (DF_45 - DF_90) / sqrt(std_90^2 + std_45^2) per speed", ""]
    for (test, factor), d in sorted(by.items()):
        if not test.endswith("_45") or (test.replace("_45", "_90"), factor) not in by:
            continue
        ref = by[(test.replace("_45", "_90"), factor)]
        z = (d["df"].mean(0) - ref["df"].mean(0)) / np.sqrt(
            d["df"].std(0) ** 2 + ref["df"].std(0) ** 2 + 1e-300
        )
        lines.append(
            f"- {test.split('_')[0]} N={factor}: "
            + ", ".join(f"v={v:.2f}: {zz:+.2f}" for v, zz in zip(d["speed"], z, strict=True))
        )
    return "\n".join(lines) + "\n"
