"""``jaxdpi fit`` on the coupled inhaler (``[fit] problem = "inhaler"``): the Hamaker
constant for which the seed-averaged FPF (or DF) of the API that left the device
matches a target, by Brent's method on ln A (:func:`jaxdpi.calibrate.solve_bracketed`).

Why derivative-free: one inhaler run is ~1e6-1e7 DEM steps of a fragmenting dose, 4-5
orders of magnitude past the ~8 us where the tangent of the microscale impact already
loses its sign (experiments/FIT_NOTES.md), so no gradient through the rollout is used.
The forward model is the count of :mod:`jaxdpi.scenarios.inhaler` (a step function of A);
every seed is run at every A (common random numbers: the same piles), and the answer's
uncertainty comes from the seed scatter through the local slope
(:func:`jaxdpi.calibrate.root_uncertainty`).

Each evaluation is one ``jaxdpi inhaler`` run per seed, in ``OUT/points/<name>/``
(``name`` = ``A<hamaker in J>_s<seed>``), run through the sweep's
:class:`jaxdpi.sweep.InhalerProblem`; its result goes to ``OUT/evaluations.json``
(written atomically after every run) together with a digest of the run settings. Resume:
rerun the same command. Finished runs are read back, Brent's sequence is replayed from
them (it is deterministic), and an interrupted run continues from its own checkpoint.
Another configuration of the runs in the same ``--out`` is refused; changing only the
target, bracket or tolerance reuses every finished run.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time

from jaxdpi.cli.config import ConfigError, Key, Schema
from jaxdpi.cli.fit import _seeds  # the seeds key means the same as in the microscale fit

SECTIONS = ("dose", "params", "gas", "coupling", "run")
EVALUATIONS = "evaluations.json"


def fit_section() -> dict[str, Key]:
    """The [fit] keys of the inhaler problem."""
    pos = {"gt": 0}
    return {
        "problem": Key(
            "microscale", str, "", "the forward model", choices=("microscale", "inhaler")
        ),
        "quantity": Key(
            "fpf", str, "", "fitted: FPF or DF of the API that left", choices=("fpf", "df")
        ),
        "target": Key(
            None, float | None, "", "target value (paper Fig. 6a: FPF 0.307)", ge=0, le=1
        ),
        "target_hamaker": Key(
            1e-19,
            float,
            "J",
            "make the target with the same seeds at this A (used when target is unset)",
            **pos,
        ),
        "seeds": Key(
            1, int | list[int], "", "number of pile seeds, or the seeds (replace [run] seed)", ge=0
        ),
        "bracket": Key([1e-20, 1e-18], tuple[float, float], "J", "Brent bracket [lo, hi]", **pos),
        "xtol": Key(0.02, float, "", "tolerance in ln A (0.02: 2 % in A)", **pos),
    }


def schema() -> Schema:
    """The inhaler fit's configuration: ``jaxdpi inhaler``'s sections and [fit]."""
    from jaxdpi.cli import inhaler

    base = inhaler.schema()
    return {**{s: base[s] for s in SECTIONS}, "fit": fit_section()}


def check(cfg: dict, source: str, given_fit: dict) -> None:
    """Refuse what cannot run (ConfigError naming the key) before anything is written."""
    from jaxdpi.cli import inhaler

    if "target" in given_fit and "target_hamaker" in given_fit:
        raise ConfigError(
            f"{source}: [fit] set either target (a value) or target_hamaker (J), not both"
        )
    lo, hi = cfg["fit"]["bracket"]
    if not lo < hi:
        raise ConfigError(f"{source}: [fit] bracket must be [lo, hi] with lo < hi (J)")
    if not _seeds(cfg["fit"]["seeds"]):
        raise ConfigError(f"{source}: [fit] seeds: at least one seed is needed")
    try:
        inhaler._dose(cfg)  # counts, factor divisibility
        inhaler._dem_params(cfg)
    except ValueError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def run_settings_digest(cfg: dict) -> str:
    """Digest of everything the runs depend on except A and the seed (which name the
    runs): the inhaler sections with params.hamaker and run.seed removed."""
    runs = {s: dict(cfg[s]) for s in SECTIONS}
    runs["params"].pop("hamaker", None)
    runs["run"].pop("seed", None)
    text = json.dumps(runs, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_name(hamaker: float, seed: int) -> str:
    return f"A{hamaker:.9e}_s{seed}"


class Evaluations:
    """``OUT/evaluations.json``: the finished runs of a fit, keyed by run name."""

    def __init__(self, out: str, digest: str):
        self.path = os.path.join(out, EVALUATIONS)
        self.digest = digest
        self.runs: dict[str, dict] = {}
        if os.path.exists(self.path):
            with open(self.path) as fh:
                held = json.load(fh)
            if held.get("run_settings") != digest:
                raise ConfigError(
                    f"{out} holds the runs of another inhaler fit configuration (run settings "
                    f"{held.get('run_settings')}, this one {digest}): choose another --out"
                )
            self.runs = held.get("runs", {})

    def save(self) -> None:
        from jaxdpi.io.atomic import atomic_write_text

        text = json.dumps({"run_settings": self.digest, "runs": self.runs}, indent=2) + "\n"
        atomic_write_text(self.path, text)


def _problem(cfg: dict, out: str):
    from jaxdpi.sweep import InhalerProblem

    return InhalerProblem({**{s: cfg[s] for s in SECTIONS}, "sweep": {}}, workdir=out)


def run(cfg: dict, out: str, log=lambda m: None, progress: bool = False, jobs: int = 1) -> dict:
    """Solve seed-mean quantity(ln A) = target by Brent's method, one inhaler run per
    (A, seed), and return the summary written to ``fit.json``.

    Args:
        cfg: the resolved configuration (:func:`schema`). out: the output folder (runs,
            evaluations.json). log: line logger. progress: the runs' own progress lines.
        jobs: runs at once, as separate processes (the seeds of one A; Brent's next A
            depends on this one's mean, so no more than the seeds run together).
    Raises:
        ValueError when a run lets no API out (its FPF/DF of what left is undefined), or
        when the bracket does not straddle the target.
    """
    import numpy as np

    from jaxdpi import calibrate as cal

    fit = cfg["fit"]
    q = fit["quantity"]
    seeds = _seeds(fit["seeds"])
    problem = _problem(cfg, out)
    store = Evaluations(out, run_settings_digest(cfg))
    t0 = time.perf_counter()
    counts = {"run": 0, "reused": 0}

    def store_run(name, point, result):
        store.runs[name] = {"hamaker_J": point["hamaker"], "seed": point["seed"], **result}
        store.save()
        problem.stored([name])
        counts["run"] += 1

    def per_seed(log_a: float) -> list[float]:
        hamaker = math.exp(log_a)
        names = [run_name(hamaker, seed) for seed in seeds]
        todo = [(n, {"hamaker": hamaker, "seed": s}) for n, s in zip(names, seeds, strict=True)]
        todo = [(n, p) for n, p in todo if n not in store.runs]
        counts["reused"] += len(seeds) - len(todo)
        for name, point in todo:
            log(f"[fit] run {name} (A = {hamaker:.6g} J, seed {point['seed']})")
        if jobs > 1 and len(todo) > 1:  # the seeds at this A as processes at once
            problem.run_parallel(
                [p for _, p in todo], [n for n, _ in todo], jobs, store_run, log=log
            )
        for name, point in todo:
            if name not in store.runs:
                (result,) = problem.run_group([point], progress=progress, names=[name])
                store_run(name, point, result)
        values = []
        for name in names:
            v = store.runs[name].get(q)
            if v is None or not math.isfinite(v):
                raise ValueError(
                    f"inhaler run {name}: no API left the device by t = "
                    f"{store.runs[name].get('t_end')} s, so its {q.upper()} of what left is "
                    "undefined; lengthen [run] end_time (s) or raise [gas] flow_lpm"
                )
            values.append(float(v))
        return values

    history = []

    def mean_value(log_a: float) -> float:
        vals = per_seed(log_a)
        m = float(np.mean(vals))
        s = float(np.std(vals, ddof=1)) if len(vals) > 1 else float("nan")
        history.append(
            {
                "hamaker_J": math.exp(log_a),
                "log_hamaker": log_a,
                "values": vals,
                "mean": m,
                "std": s,
            }
        )
        log(f"[fit] A = {math.exp(log_a):.6g} J: {q} of what left {m:.4f} over {len(vals)} seed(s)")
        return m

    if fit["target"] is not None:
        target, source = float(fit["target"]), "given"
    else:
        target = mean_value(math.log(fit["target_hamaker"]))
        source = f"the inhaler at A = {fit['target_hamaker']:.6g} J, same seeds"
        log(f"[fit] target {q} = {target:.6f} ({source})")
    lo, hi = (math.log(v) for v in fit["bracket"])
    try:
        root = cal.solve_bracketed(mean_value, target, bracket=(lo, hi), xtol=fit["xtol"])
    except ValueError as exc:  # the runs made so far stay in OUT for the next try
        raise ValueError(
            f"{exc}; the finished runs are kept: widen [fit] bracket and rerun"
        ) from None
    seen = {h["log_hamaker"]: h for h in history}
    pts = sorted(seen)
    unc = cal.root_uncertainty(
        pts, [seen[p]["mean"] for p in pts], [seen[p]["std"] for p in pts], len(seeds), root.log_a
    )
    delta = unc["delta_log_a"]
    log(
        f"[fit] Brent on [{fit['bracket'][0]:.3g}, {fit['bracket'][1]:.3g}] J: A = "
        f"{root.hamaker:.6g} J after {root.evaluations} evaluations ({counts['run']} runs now, "
        f"{counts['reused']} read back)"
        + (
            f", seed scatter +- {100 * (math.exp(delta) - 1):.1f} % in A"
            if math.isfinite(delta)
            else ""
        )
    )
    return {
        "problem": "inhaler",
        "hamaker_J": root.hamaker,
        "log_hamaker": root.log_a,
        "converged": True,
        "evaluations": root.evaluations,
        "runs_total": len(seen) * len(seeds),
        "runs_this_session": counts["run"],
        "target": target,
        "target_source": source,
        "quantity": q,
        "seeds": seeds,
        "uncertainty": {
            **unc,
            "hamaker_range_J": (
                [root.hamaker * math.exp(-delta), root.hamaker * math.exp(delta)]
                if math.isfinite(delta)
                else None
            ),
        },
        "history": history,
        "seconds": time.perf_counter() - t0,
    }
