"""Parameter sweeps: points, grouping by array shape, batched runs, the collapse abscissa.

A sweep is a base configuration of one *problem* plus swept *axes* (:data:`AXES`):

* ``[grid]``: axes crossed with each other (a Cartesian product);
* ``[list]``: axes of equal length zipped into rows (e.g. the paper's Table 6 groups:
  ``api_diameter``, ``s_min``, ``api_density`` per group, with an optional ``label``);

the points are every list row crossed with every grid combination (an empty part counts
as one). Axes not swept take the base configuration's value.

Running. Points whose systems have the same array shapes (same particle sizes, counts
and coarsening factor; Hamaker constant, s_min, density, speed and seed may differ) form
one *group* and run as one compiled batched call: ``vmap`` over the stacked parameter
pytrees and initial states (:func:`jaxdpi.scenarios.impact.run_impact_members`), the
batch axis sharded over every local device (:mod:`jaxdpi.runner.shard`). Groups are
found automatically (:func:`group_points`).

Resume (rerun the same command, or :func:`run` with the same store):

* between groups: the results file (:mod:`jaxdpi.io.sweep_results`) is written
  atomically after every group, and groups whose points it holds are skipped;
* inside a group: a microscale group runs on :func:`jaxdpi.runner.drive` with a
  checkpoint of the whole batch after every stopping-rule check
  (``OUT/checkpoints/group_<k>.json`` + leaves, the runner's checkpoint format, written
  by :func:`jaxdpi.scenarios.impact.run_impact_members`), so an interrupted group (Ctrl-C
  or kill) continues from its last check, bit for bit; the checkpoint is removed once
  the group is in the results file. Its header holds the batch's settings (layout, run
  control, speeds, a digest of every member's start and parameters): a checkpoint of
  another batch (the configuration changed in anything the group depends on) is
  refused with a ValueError naming it; the results file refuses any changed
  configuration before that (its config hash). Formation is redone on resume
  (deterministic per seed; the digest checks it gave the same starts);
* an inhaler point is a whole ``jaxdpi inhaler`` run with its own checkpoint
  (``OUT/points/<name>/checkpoint.json``, after every output), resumed with ``--resume``
  and removed once the point is stored; the point's configuration is rewritten when
  it changed, so the inhaler's own header check refuses a stale checkpoint.

Ctrl-C raises :class:`jaxdpi.runner.Interrupted` naming the group and its last
checkpoint (the CLI prints one line and exits 130).

Problems: ``microscale`` (agglomerate impacts, :class:`MicroscaleProblem`). Agglomerates
are formed once per (layout, density, seed) with the base parameters and reused at
every swept Hamaker constant / s_min / speed (common random numbers: the differences
between points are the parameters', not the configurations'). ``inhaler``
(:class:`InhalerProblem`): one coupled run per point, not batched.

The collapse abscissa of the paper's Fig. 14, :func:`cohesive_acceleration`, is
computed for each point from the force law itself.

The run loop writes no files: :func:`run` takes a ``store`` (see
:class:`jaxdpi.io.sweep_results.SweepFile`) that remembers finished points and owns the
group checkpoints' paths (and removes them). The microscale problem writes only through
the impact runner's checkpoint; an inhaler point is a whole ``jaxdpi inhaler`` run, so
that problem writes its point's configuration and the run writes its folder.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np


class Axis(NamedTuple):
    unit: str
    help: str
    integer: bool = False


# name -> Axis. The microscale problem uses all but ``ramp`` (an inhaler inlet setting),
# the inhaler all but ``speed`` (an impact setting).
AXES = {
    "hamaker": Axis("J", "Hamaker constant A, particle-particle"),
    "api_diameter": Axis("m", "API primary diameter (API count from sweep.mass_fraction)"),
    "api_density": Axis("kg/m^3", "API density"),
    "s_min": Axis("m", "minimum separation of the van der Waals law"),
    "speed": Axis("m/s", "normal impact speed (microscale)"),
    "ramp": Axis("m/s^2", "inlet velocity ramp rate (inhaler; paper 150, 75 in Table 6 group 5)"),
    "factor": Axis("", "coarsening factor N (divides the API count)", integer=True),
    "seed": Axis("", "agglomerate formation seed", integer=True),
}


# ------------------------------------------------------------------ points
def expand_points(grid: dict, rows: dict, base: dict) -> list[dict]:
    """Every point of a sweep as {axis: value} (plus 'label' if the list has labels).

    Args:
        grid: {axis: [values]} crossed with each other.
        rows: {axis: [values]} of equal lengths, zipped (may hold 'label': [str]).
        base: {axis: value} for axes not swept.

    Raises:
        ValueError naming an unknown axis, an axis in both parts, unequal list lengths
        or an empty axis.
    """
    for part, table in (("grid", grid), ("list", rows)):
        for name, values in table.items():
            if name not in AXES and not (part == "list" and name == "label"):
                raise ValueError(f"[{part}] {name}: not a sweep axis; choose from {sorted(AXES)}")
            if len(values) == 0:
                raise ValueError(f"[{part}] {name}: give at least one value")
    both = sorted(set(grid) & set(rows))
    if both:
        raise ValueError(f"axes {both} are in both [grid] and [list]; put each in one")
    lengths = {name: len(v) for name, v in rows.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"[list] axes must have equal lengths, got {lengths}")
    n_rows = next(iter(lengths.values()), 1)
    row_dicts = [{name: rows[name][k] for name in rows} for k in range(n_rows)]
    names = list(grid)
    points = []
    for row in row_dicts:
        for combo in itertools.product(*(grid[n] for n in names)):
            p = dict(base)
            p.update(row)
            p.update(dict(zip(names, combo, strict=True)))
            for name, axis in AXES.items():
                if name in p and axis.integer:
                    p[name] = int(p[name])
                elif name in p:
                    p[name] = float(p[name])
            points.append(p)
    return points


def swept_axes(grid: dict, rows: dict) -> list[str]:
    """The axes that take more than one value, in [list] then [grid] order."""
    out = [n for n, v in rows.items() if n != "label" and len(set(v)) > 1]
    return out + [n for n, v in grid.items() if len(set(v)) > 1]


def point_names(n: int) -> list[str]:
    """Stable point names p00000, p00001, ... (the order of :func:`expand_points`)."""
    return [f"p{k:05d}" for k in range(n)]


def group_points(points: list[dict], key) -> dict:
    """{layout key: [point indices]} in first-appearance order (``key(point)`` hashable)."""
    groups: dict = {}
    for k, p in enumerate(points):
        groups.setdefault(key(p), []).append(k)
    return groups


# ------------------------------------------------------------------ collapse abscissa
def max_cohesive_force(params, carrier_diameter, api_diameter) -> float:
    """Largest carrier-API van der Waals force (N) of the force law in use: at contact
    (saturated at s_min, softened if ``params`` are), for one primary API on a carrier.

    It is the force law itself (:func:`jaxdpi.dem.forces.cohesion_magnitude` with the
    sphere-sphere Hamaker law), not its small-gap limit A d_API / (12 s_min^2)."""
    from jaxdpi.dem.forces import cohesion_magnitude, hamaker_sphere_sphere

    r_c, r_a = 0.5 * float(carrier_diameter), 0.5 * float(api_diameter)
    r_star = r_c * r_a / (r_c + r_a)
    f = cohesion_magnitude(
        lambda a, s: hamaker_sphere_sphere(a, s, r_c, r_a),
        jnp.asarray(params.hamaker),
        jnp.asarray(-1e-12),  # touching: the saturated branch
        jnp.asarray(params.s_min),
        jnp.asarray(r_star),
        jnp.asarray(params.soft_theta),
        jnp.asarray(params.soft_shift),
        jnp.asarray(params.soft_gap),
    )
    return float(f)


def cohesive_acceleration(params, carrier_diameter, api_diameter, api_density) -> float:
    """The paper's Fig. 14 abscissa (m/s^2): :func:`max_cohesive_force` per primary API
    mass rho pi d^3 / 6. Scales as A / (rho d^2 s_min^2) for a carrier much larger than
    the API. Representative API: forces and masses both carry N, so the ratio is the
    primary's; a parcel counts as the primaries it holds, likewise."""
    mass = float(api_density) * np.pi * float(api_diameter) ** 3 / 6.0
    return max_cohesive_force(params, carrier_diameter, api_diameter) / mass


# ------------------------------------------------------------------ the collapse measure
def monotone_fit(x, y):
    """Least-squares non-decreasing fit of y against x (pool adjacent violators).

    Returns fitted values in the order of the inputs (ties in x get one value)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    order = np.argsort(x, kind="stable")
    blocks: list[list[float]] = []  # [sum, count]
    for v in y[order]:
        blocks.append([v, 1.0])
        while len(blocks) > 1 and blocks[-2][0] / blocks[-2][1] > blocks[-1][0] / blocks[-1][1]:
            s, c = blocks.pop()
            blocks[-1][0] += s
            blocks[-1][1] += c
    fitted = np.concatenate([np.full(int(c), s / c) for s, c in blocks])
    out = np.empty_like(fitted)
    out[order] = fitted
    # equal abscissae share one value (their mean)
    for xv in np.unique(x):
        m = x == xv
        out[m] = out[m].mean()
    return out


def crossing(abscissa, value, level: float = 0.5) -> float:
    """The abscissa at which one group's curve first reaches ``level`` (its points sorted
    by abscissa, linear in log abscissa between neighbours); nan if it never does.

    On a coarse grid (half-decades of A) the curves of groups that do not collapse can
    still interleave, so that one monotone curve passes through all their points and
    the scatter of :func:`collapse_quality` sees nothing; where each curve crosses
    ``level`` (DF 1/2) compares the groups' positions on the abscissa between grid
    points."""
    x, v = np.log(np.asarray(abscissa, float)), np.asarray(value, float)
    order = np.argsort(x, kind="stable")
    x, v = x[order], v[order] - level
    for k in range(len(x)):
        if v[k] == 0:
            return float(np.exp(x[k]))
        if k + 1 < len(x) and v[k] * v[k + 1] < 0:
            t = v[k] / (v[k] - v[k + 1])
            return float(np.exp(x[k] + t * (x[k + 1] - x[k])))
    return float("nan")


def collapse_quality(abscissa, value, group, hamaker, increasing=False) -> dict:
    """How well groups collapse onto one monotone curve of ``value`` against ``abscissa``.

    DF falls as the cohesive acceleration grows, so the fitted curve is non-increasing
    unless ``increasing``.

    Args:
        abscissa, value, group, hamaker: (P,) per point (group labels hashable).

    Returns:
        {'scatter': RMS residual of every point about one monotone fit in log abscissa,
         'spread_at_equal_A': RMS over Hamaker values (present in >= 2 groups) of the
         standard deviation across groups of the group-mean value,
         'ratio': scatter / spread (< 1: the abscissa collapses what A alone separates),
         'half_points': {group: abscissa where its curve crosses 1/2 (:func:`crossing`)},
         'half_point_spread': the largest over the smallest finite half-point (1: the
         groups reach 1/2 at one abscissa; nan with fewer than two)}.
    """
    a = np.log(np.asarray(abscissa, float))
    v = np.asarray(value, float)
    sign = 1.0 if increasing else -1.0
    fit = sign * monotone_fit(a, sign * v)
    scatter = float(np.sqrt(np.mean((v - fit) ** 2)))
    g = np.asarray(group)
    h = np.asarray(hamaker, float)
    spreads = []
    for hv in np.unique(h):
        m = h == hv
        means = [v[m & (g == gv)].mean() for gv in np.unique(g[m])]
        if len(means) >= 2:
            spreads.append(np.std(means))
    spread = float(np.sqrt(np.mean(np.square(spreads)))) if spreads else float("nan")
    ab = np.asarray(abscissa, float)
    halves = {str(gv): crossing(ab[g == gv], v[g == gv]) for gv in np.unique(g)}
    finite = [x for x in halves.values() if np.isfinite(x)]
    half_spread = max(finite) / min(finite) if len(finite) >= 2 else float("nan")
    return {
        "scatter": scatter,
        "spread_at_equal_A": spread,
        # no spread at equal A (groups alike there): a ratio of nothing to nothing
        "ratio": scatter / spread if spread > 0 else (float("nan") if scatter == 0 else float("inf")),
        "half_points": halves,
        "half_point_spread": float(half_spread),
    }


def collapse_curves(points: list[dict], results: list[dict], by: str = "label") -> dict:
    """Group curves of a collapse sweep, averaged over seeds and speeds.

    Returns:
        {group: {hamaker: {'x': abscissa (m/s^2), 'df', 'df_std', 'fpf', 'fpf_std',
        'v2': mean squared impact speed (m^2/s^2; nan without speeds), 'ramp': mean inlet
        ramp rate (m/s^2; nan without ramps), 'n': points}}}
        with each group's Hamaker constants in increasing order.
    """
    cells: dict = {}
    for p, r in zip(points, results, strict=True):
        c = cells.setdefault(p.get(by, ""), {}).setdefault(p["hamaker"], [])
        c.append(
            (
                float(r["cohesive_acceleration"]),
                float(r["df"]),
                float(r["fpf"]),
                float(p.get("speed", np.nan)),
                float(p.get("ramp", np.nan)),
            )
        )
    out = {}
    for group, by_a in cells.items():
        out[group] = {}
        for a, rows in sorted(by_a.items()):
            rows = np.asarray(rows)
            out[group][a] = {
                "x": float(rows[0, 0]),
                "df": float(rows[:, 1].mean()),
                "df_std": float(rows[:, 1].std()),
                "fpf": float(rows[:, 2].mean()),
                "fpf_std": float(rows[:, 2].std()),
                "v2": float(np.mean(rows[:, 3] ** 2)),
                "ramp": float(np.mean(rows[:, 4])),
                "n": len(rows),
            }
    return out


def collapse_report(curves: dict, carrier_diameter: float | None = None) -> dict:
    """:func:`collapse_quality` of DF and FPF against the abscissae that apply: ``A`` (the
    Hamaker constant alone: the null hypothesis), ``a_coh`` (the paper's cohesive
    acceleration); when impact speeds are known, ``a_coh / (v^2 / d_c)`` (made
    dimensionless with the impact's own deceleration scale, the microscale counterpart of
    the paper's attempt with the ramp rate); when inlet ramp rates are known (inhaler
    points), ``a_coh / ramp``, the paper's own attempt. (Dividing by g, the paper's other
    attempt, rescales every point alike, so it cannot change how well they collapse.)

    Returns {'df': {abscissa name: quality dict}, 'fpf': {...}}.
    """
    flat = [(g, a, c) for g, by_a in curves.items() for a, c in by_a.items()]
    groups = [g for g, _, _ in flat]
    hamaker = np.array([a for _, a, _ in flat])
    x = np.array([c["x"] for _, _, c in flat])
    v2 = np.array([c["v2"] for _, _, c in flat])
    ramp = np.array([c.get("ramp", np.nan) for _, _, c in flat])
    abscissae = {"A": hamaker, "a_coh": x}
    if carrier_diameter is not None and np.all(np.isfinite(v2)):
        abscissae["a_coh / (v^2 / d_c)"] = x / (v2 / carrier_diameter)
    if np.all(np.isfinite(ramp)):
        abscissae["a_coh / ramp"] = x / ramp
    out = {}
    for what in ("df", "fpf"):
        y = np.array([c[what] for _, _, c in flat])
        out[what] = {
            name: collapse_quality(ab, y, groups, hamaker) for name, ab in abscissae.items()
        }
    return out


def collapse_markdown(report: dict) -> str:
    """A markdown table of :func:`collapse_report`."""
    lines = [
        "| response | abscissa | scatter about one curve | spread between groups at equal A "
        "| ratio | half-point spread (max/min) |",
        "|---|---|---|---|---|---|",
    ]
    for what, by_ab in report.items():
        for name, q in by_ab.items():
            lines.append(
                f"| {what.upper()} | {name} | {q['scatter']:.3f} | {q['spread_at_equal_A']:.3f} "
                f"| {q['ratio']:.2f} | {q.get('half_point_spread', float('nan')):.2f} |"
            )
    return "\n".join(lines)


# ------------------------------------------------------------------ the microscale problem
class MicroscaleProblem:
    """Agglomerate impacts (paper section 3.1) as a sweep problem.

    Args:
        cfg: resolved configuration with the microscale sections ``agglomerate``,
            ``params``, ``impact``, ``formation`` and ``sweep`` (``test``,
            ``mass_fraction``, ``representatives``).
    """

    name = "microscale"
    axes = tuple(a for a in AXES if a != "ramp")

    def __init__(self, cfg: dict, workdir=None):  # workdir unused: checkpoints via the store
        from jaxdpi.dem import DEMParams
        from jaxdpi.metrics import check_cutoff
        from jaxdpi.scenarios.impact import ImpactSpec
        from jaxdpi.scenarios.microscale import TEST_TYPES

        sw = cfg["sweep"]
        if sw["test"] not in TEST_TYPES:
            raise ValueError(f"sweep.test: {sw['test']!r}; choose from {sorted(TEST_TYPES)}")
        target, angle = TEST_TYPES[sw["test"]]
        imp = dict(cfg["impact"])
        for bad in ("target", "angle_deg"):
            if bad in imp:
                raise ValueError(f"impact.{bad} is set by sweep.test, not in [impact]")
        if "cutoff" in imp:
            check_cutoff(imp["cutoff"])
        self.impact = ImpactSpec(target=target, angle_deg=angle, **imp)
        self.base_params = DEMParams.create(**cfg["params"])
        self.agglomerate = dict(cfg["agglomerate"])
        self.formation = dict(cfg["formation"])
        if "insert_gap" in self.formation:
            self.formation["insert_gap"] = tuple(self.formation["insert_gap"])
        self.time_step = sw.get("time_step", "fixed")
        if self.time_step not in ("fixed", "recommended"):
            raise ValueError(
                f"sweep.time_step: {self.time_step!r}; choose 'fixed' or 'recommended'"
            )
        self.mass_fraction = sw.get("mass_fraction")
        self.representatives = sw.get("representatives")
        self._formed: dict = {}

    def base_point(self, cfg: dict) -> dict:
        """Axis values of the base configuration."""
        a, sw = cfg["agglomerate"], cfg["sweep"]
        return {
            "hamaker": float(cfg["params"]["hamaker"]),
            "api_diameter": float(a["api_diameter"]),
            "api_density": float(a["density_api"]),
            "s_min": float(cfg["params"]["s_min"]),
            "speed": float(sw["speed"]),
            "factor": int(sw["factor"]),
            "seed": int(sw["seed"]),
        }

    # ---------------------------------------------------------------- layout
    def n_api(self, point) -> int:
        """API primaries per carrier: from ``sweep.mass_fraction`` (paper Table 6) if set,
        else ``agglomerate.n_api``."""
        from jaxdpi.scenarios.agglomerate import api_count

        if self.mass_fraction is None:
            return int(self.agglomerate["n_api"])
        return api_count(
            self.mass_fraction,
            self.agglomerate["carrier_diameter"],
            point["api_diameter"],
            self.agglomerate["density_carrier"],
            point["api_density"],
        )

    def spec(self, point):
        """The :class:`AgglomerateSpec` of a point (ValueError if N does not fit)."""
        from jaxdpi.scenarios.agglomerate import AgglomerateSpec

        n_api = self.n_api(point)
        factor = point["factor"]
        if self.representatives is not None:
            reps = int(self.representatives)
            if n_api % reps:
                raise ValueError(
                    f"sweep.representatives = {reps} does not divide the {n_api} API per "
                    f"carrier of d_API = {point['api_diameter']:.3g} m, rho_API = "
                    f"{point['api_density']:.4g} kg/m^3; choose a divisor of {n_api}"
                )
            factor = n_api // reps
        agg = {k: v for k, v in self.agglomerate.items() if k != "n_api"}
        agg.update(api_diameter=point["api_diameter"], density_api=point["api_density"])
        return AgglomerateSpec(**agg, n_api=n_api, factor=factor)

    def layout_key(self, point):
        """Points with equal keys share array shapes (and one compiled batch)."""
        s = self.spec(point)
        return (s.carrier_diameter, s.api_diameter, s.n_api, s.factor, s.method)

    @staticmethod
    def describe(key) -> str:
        """One line naming a layout key."""
        carrier, api, n_api, factor, method = key
        return f"d_API {api * 1e6:.3g} um, {n_api} API, N {factor}, {method}"

    def params(self, point):
        """DEMParams of a point: the base with its Hamaker constant and s_min (the
        sweeps run unsoftened: soft_gap follows s_min)."""
        import equinox as eqx

        return eqx.tree_at(
            lambda p: (p.hamaker, p.s_min, p.soft_gap),
            self.base_params,
            tuple(jnp.asarray(point[k], jnp.float64) for k in ("hamaker", "s_min", "s_min")),
        )

    def abscissa(self, point) -> float:
        return cohesive_acceleration(
            self.params(point),
            self.agglomerate["carrier_diameter"],
            point["api_diameter"],
            point["api_density"],
        )

    def check(self, points) -> None:
        """Validate every point before anything runs (factors, monolayers, time steps)."""
        from jaxdpi.scenarios.agglomerate import check_monolayer
        from jaxdpi.scenarios.impact import check_speeds

        check_speeds([p["speed"] for p in points])
        for p in points:
            for name in ("hamaker", "s_min", "api_diameter", "api_density"):
                if not (np.isfinite(p[name]) and p[name] > 0):
                    raise ValueError(
                        f"sweep axis {name} must be a finite number > 0, got {p[name]}"
                    )
            try:
                check_monolayer(self.spec(p))
            except ValueError as exc:
                where = ", ".join(
                    f"{k} = {p[k]:.4g}" for k in ("api_diameter", "api_density", "factor")
                )
                raise ValueError(f"sweep point ({where}): {exc}") from None

    # ---------------------------------------------------------------- running
    def impact_for(self, spec, max_speed):
        """The ImpactSpec of a layout: ``impact.dt``, or with ``sweep.time_step =
        'recommended'`` the smaller of it and the layout's recommended step (t_c / 20 of
        its stiffest contact at ``max_speed``; 2 um API need about 1.3e-9 s)."""
        from jaxdpi.dem.timestep import advise
        from jaxdpi.scenarios.agglomerate import agglomerate_particles, formation_params

        imp = self.impact
        if self.time_step == "fixed":
            return imp
        one = agglomerate_particles(spec, np.zeros((spec.n_sim, 3)))
        v = max_speed * (2.0 if imp.target == "agglomerate" else 1.0)
        v /= np.sin(np.deg2rad(imp.angle_deg))
        rec = advise(one, formation_params(self.base_params), v)["recommended_dt"]
        return dataclasses.replace(imp, dt=min(imp.dt, float(rec)))

    def _formed_positions(self, spec, seeds):
        """(S, n_sim, 3) API positions for ``seeds`` of ``spec``, formed once each."""
        from jaxdpi.scenarios.agglomerate import form_agglomerates

        todo = [s for s in dict.fromkeys(seeds) if (spec, s) not in self._formed]
        if todo:
            f = form_agglomerates(spec, todo, self.base_params, **self.formation)
            for k, s in enumerate(todo):
                self._formed[(spec, s)] = f.api_positions[k]
        return np.stack([self._formed[(spec, s)] for s in seeds])

    def run_group(
        self, points, mesh=None, progress=False, label=None, names=None, checkpoint=None
    ) -> list[dict]:
        """Run points of one layout as one batched call; one result dict per point.

        ``checkpoint``: optional checkpoint header path of the group. The batch then runs
        with a checkpoint after every stopping-rule check and, if the file exists,
        resumes from it, bit for bit (:func:`jaxdpi.scenarios.impact.run_impact_members`;
        a checkpoint of another batch, e.g. of a changed configuration, is refused with
        a ValueError naming it). Formation is redone on resume: it is deterministic per
        seed, and the checkpoint's digest of every member's start checks that it gave
        the same agglomerates. The caller removes the checkpoint once the results are
        stored."""
        from jaxdpi.runner.resume import earlier_wall_s
        from jaxdpi.scenarios._batch import stack as stack_params
        from jaxdpi.scenarios.impact import (
            PAIR_SEED_OFFSET,
            pair_impact_particles,
            run_impact_members,
            wall_impact_particles,
        )

        t0 = time.perf_counter()
        earlier = 0.0 if checkpoint is None else (earlier_wall_s(checkpoint, "impact") or 0.0)
        specs = [self.spec(p) for p in points]
        imp = self.impact_for(specs[0], max(p["speed"] for p in points))
        by_spec: dict = {}  # one batched formation per spec for all the group's seeds
        for p, spec in zip(points, specs, strict=True):
            by_spec.setdefault(spec, []).append(p["seed"])
            if imp.target == "agglomerate":
                by_spec[spec].append(p["seed"] + PAIR_SEED_OFFSET)
        for spec, seeds in by_spec.items():
            self._formed_positions(spec, seeds)
        members = []
        for p, spec in zip(points, specs, strict=True):
            api_a = self._formed_positions(spec, [p["seed"]])[0]
            if imp.target == "wall":
                members.append(wall_impact_particles(spec, imp, api_a, p["speed"]))
            else:
                api_b = self._formed_positions(spec, [p["seed"] + PAIR_SEED_OFFSET])[0]
                members.append(pair_impact_particles(spec, imp, api_a, api_b, p["speed"]))
        params = stack_params([self.params(p) for p in points])
        r = run_impact_members(
            specs[0],
            imp,
            members,
            [p["speed"] for p in points],
            params,
            progress=progress,
            label=label,
            mesh=mesh,
            checkpoint=checkpoint,
        )
        wall = (time.perf_counter() - t0 + earlier) / len(points)
        out = []
        for k, p in enumerate(points):
            out.append(
                {
                    "df": float(r.df[k]),
                    "fpf": float(r.fpf[k]),
                    "size_fraction": np.asarray(r.size_fraction[k]),
                    "settled": bool(r.settled[k]),
                    "t_end": float(r.t_end[k]),
                    "steps": int(r.steps[k]),
                    "n_sim": int(specs[k].n_sim),
                    "factor_used": int(specs[k].factor),
                    "n_api": int(specs[k].n_api),
                    "dt": float(imp.dt),
                    "cohesive_acceleration": self.abscissa(p),
                    "wall_time_s": wall,
                }
            )
        return out


class InhalerProblem:
    """The coupled screen-haler run (``jaxdpi inhaler``) as a sweep problem.

    Each point is one complete inhaler run in ``workdir/points/<name>/`` (checkpoint,
    results, figures; its configuration in ``points/<name>.toml``), run through the command's
    own code, so an interrupted point resumes inside the run, from its last checkpoint
    (removed by :meth:`stored` once the point is in the sweep's results file).
    Coupled runs are not batched yet: every point is a group of its own (a batch axis
    over coupled states with their host-side list rebuilds is future work).

    Axes: hamaker, s_min (params), api_diameter, api_density, factor (dose), ramp
    (gas.ramp_rate), seed (run.seed). With ``sweep.mass_fraction`` the API per carrier
    follow from the mass fraction (dose.api_per_carrier unset), as in Table 6.
    Results per point: DF and FPF of the API that left (``df``, ``fpf``), of the whole
    dose, the fraction of carriers out, and the abscissa with the real (unsoftened)
    Hamaker law, as the paper quotes it.
    """

    name = "inhaler"
    axes = tuple(a for a in AXES if a != "speed")
    SECTIONS = ("dose", "params", "gas", "coupling", "run")
    _WHERE = {
        "hamaker": ("params", "hamaker"),
        "s_min": ("params", "s_min"),
        "api_diameter": ("dose", "api_diameter"),
        "api_density": ("dose", "density_api"),
        "factor": ("dose", "factor"),
        "ramp": ("gas", "ramp_rate"),
        "seed": ("run", "seed"),
    }

    def __init__(self, cfg: dict, workdir=None):
        from jaxdpi.cli import inhaler as cli_inhaler

        schema = cli_inhaler.schema()
        # every key explicit (keys whose default is None are absent from a resolved TOML)
        self.base = {
            s: {k: cfg.get(s, {}).get(k, key.default) for k, key in schema[s].items()}
            for s in self.SECTIONS
        }
        self.mass_fraction = cfg["sweep"].get("mass_fraction")
        self.workdir = workdir

    def base_point(self, cfg: dict) -> dict:
        out = {}
        for axis, (section, key) in self._WHERE.items():
            value = cfg[section].get(key)
            if value is not None:
                out[axis] = value
        return out

    def config(self, point) -> dict:
        """The inhaler configuration of a point (sections dose ... run)."""
        cfg = {s: dict(v) for s, v in self.base.items()}
        for axis, (section, key) in self._WHERE.items():
            if axis in point:
                cfg[section][key] = point[axis]
        if self.mass_fraction is not None:
            from jaxdpi.cli import inhaler as cli_inhaler

            cfg["dose"]["mass_fraction"] = self.mass_fraction
            cfg["dose"]["api_per_carrier"] = None
            # The point runs from its TOML, where an unset count reads back as the schema's
            # default (130): write the count the mass fraction gives (method and N do not
            # enter it, so the probe uses N = 1 and cannot fail on divisibility).
            probe = {**cfg, "dose": {**cfg["dose"], "method": "full", "factor": 1}}
            cfg["dose"]["api_per_carrier"] = cli_inhaler._dose(probe).n_api_per_carrier
        return cfg

    def check(self, points) -> None:
        from jaxdpi.cli import inhaler as cli_inhaler

        if self.workdir is None:
            raise ValueError("the inhaler problem needs a working folder (the sweep's --out)")
        for k, p in enumerate(points):
            cfg = self.config(p)
            try:
                cli_inhaler._dose(cfg)  # counts, factor divisibility
                cli_inhaler._dem_params(cfg)
            except ValueError as exc:
                raise ValueError(f"sweep point {k} ({_short(p)}): {exc}") from None

    def layout_key(self, point):
        # one coupled run per group: the key is the point itself
        return tuple(sorted((k, v) for k, v in point.items()))

    @staticmethod
    def describe(key) -> str:
        return "inhaler run " + _short(dict(key))

    def abscissa(self, point) -> float:
        from jaxdpi.dem import DEMParams

        cfg = self.config(point)
        params = DEMParams.create(hamaker=cfg["params"]["hamaker"], s_min=cfg["params"]["s_min"])
        return cohesive_acceleration(
            params,
            cfg["dose"]["carrier_diameter"],
            cfg["dose"]["api_diameter"],
            cfg["dose"]["density_api"],
        )

    def _folder(self, name) -> str:
        import os

        return os.path.join(os.fspath(self.workdir), "points", name)

    def run_group(
        self, points, mesh=None, progress=False, label=None, names=None, checkpoint=None
    ) -> list[dict]:
        """Run each point as a ``jaxdpi inhaler`` run in ``points/<name>/``.

        ``checkpoint`` (the sweep's group checkpoint) is not used: a coupled run keeps
        its own, ``points/<name>/checkpoint.json``, written by the inhaler command after
        every output, and the point resumes from it with ``--resume``. The point's
        configuration ``points/<name>.toml`` is rewritten whenever it differs from the
        sweep's, so a checkpoint of a changed configuration is refused by the inhaler's
        header check ("settings differ from the run in ...") instead of being resumed."""
        import argparse

        from jaxdpi.cli import inhaler as cli_inhaler

        out = []
        for k, p in enumerate(points):
            name = names[k] if names else f"point_{k}"
            cfg_path, folder, resume = self._prepare(p, name)
            t0 = time.perf_counter()
            args = argparse.Namespace(
                config=cfg_path,
                out=folder,
                resume=resume,
                quiet=not progress,
                print_config=False,
                compare=None,
            )
            if cli_inhaler.main(args) != 0:
                raise RuntimeError(f"inhaler run of sweep point {name} failed")
            out.append(self._result(p, folder, time.perf_counter() - t0))
        return out

    def run_parallel(self, points, names, jobs: int, on_done, log=print, poll_s: float = 2.0):
        """Run points as separate ``python -m jaxdpi inhaler`` processes, at most ``jobs``
        at once (each coupled run keeps about one core busy: two on a 2-core CPU finish
        sooner than one after the other). ``on_done(name, point, result)`` is called in
        this process as each one finishes (the results file has one writer), in the order
        they finish. A run's output goes to ``points/<name>.log``.

        Ctrl-C (or any error here) sends SIGINT to the running points, which write their
        checkpoint and stop; the exception is re-raised. A point whose run fails raises
        RuntimeError naming its log, after the others running have finished.
        """
        import signal
        import subprocess
        import threading

        pending = list(zip(names, points, strict=True))
        running, failed = [], []

        def on_term(*_):  # kill(1) of this process: stop the points as Ctrl-C does
            raise KeyboardInterrupt

        main_thread = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGTERM, on_term) if main_thread else None
        previous_int = signal.getsignal(signal.SIGINT)
        if main_thread and previous_int is signal.SIG_IGN:
            # started in the background (SIGINT ignored, and inherited so by the points'
            # processes): handle it here, so that the points are started with the default
            # action and can be stopped at a checkpoint
            signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            while pending or running:
                while pending and len(running) < jobs and not failed:
                    name, p = pending.pop(0)
                    cfg_path, folder, resume = self._prepare(p, name)
                    cmd = self.command(cfg_path, folder, resume)
                    # beside the run folder: the inhaler refuses a non-empty folder of no run
                    logf = open(folder + ".log", "a")  # noqa: SIM115
                    proc = subprocess.Popen(cmd, stdout=logf, stderr=subprocess.STDOUT)
                    running.append((name, p, folder, proc, logf, time.perf_counter()))
                    log(f"point {name}: started ({'resumed' if resume else 'new'}), pid {proc.pid}")
                still = []
                for item in running:
                    name, p, folder, proc, logf, t0 = item
                    if proc.poll() is None:
                        still.append(item)
                        continue
                    logf.close()
                    if proc.returncode != 0:
                        failed.append(f"{name} (exit {proc.returncode}, see {folder}.log)")
                        continue
                    result = self._result(p, folder, time.perf_counter() - t0)
                    on_done(name, p, result)
                    log(
                        f"point {name}: done in {result['wall_time_s']:.0f} s, DF {result['df']:.3f}"
                    )
                running = still
                if failed and not running:
                    raise RuntimeError(
                        "inhaler run of sweep point " + "; ".join(failed) + " failed"
                    )
                if running:
                    time.sleep(poll_s)
        except BaseException:
            for _, _, _, proc, _, _ in running:  # let them checkpoint and stop
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)
            for _, _, _, proc, logf, _ in running:
                try:
                    proc.wait(timeout=120)
                except subprocess.TimeoutExpired:
                    proc.kill()
                logf.close()
            raise
        finally:
            if main_thread:
                signal.signal(signal.SIGTERM, previous)
                signal.signal(signal.SIGINT, previous_int)

    @staticmethod
    def command(cfg_path: str, folder: str, resume: bool) -> list[str]:
        """The command line of one point's run (a process of its own)."""
        import sys

        cmd = [sys.executable, "-m", "jaxdpi", "inhaler", "--config", cfg_path, "--out", folder]
        return cmd + ["--quiet"] + (["--resume"] if resume else [])

    def _prepare(self, point, name):
        """Write the point's configuration (when it changed) -> (its path, the run
        folder, whether the run resumes from a checkpoint there)."""
        import os
        from pathlib import Path

        from jaxdpi.cli import config as cli_config
        from jaxdpi.cli import inhaler as cli_inhaler
        from jaxdpi.io.atomic import atomic_write_text

        folder = self._folder(name)
        root = os.path.dirname(folder)
        os.makedirs(root, exist_ok=True)
        cfg_path = os.path.join(root, f"{name}.toml")
        text = cli_config.to_toml(self.config(point), cli_inhaler.schema(), comments=False)
        if not os.path.exists(cfg_path) or Path(cfg_path).read_text() != text:
            atomic_write_text(cfg_path, text)
        resume = os.path.exists(os.path.join(folder, cli_inhaler.CHECKPOINT))
        return cfg_path, folder, resume

    def _result(self, point, folder, wall_time_s) -> dict:
        """The sweep's results of a finished run, from its ``summary.json``."""
        import json
        import os

        with open(os.path.join(folder, "summary.json")) as fh:
            summ = json.load(fh)

        def num(key):
            v = summ.get(key)  # null in summary.json: nothing to measure (e.g. none left)
            return float("nan") if v is None else float(v)

        return {
            "df": num("df_exit"),
            "fpf": num("fpf_exit"),
            "df_dose": num("df_dose"),
            "fpf_dose": num("fpf_dose"),
            "carrier_exited_fraction": num("carrier_exited_fraction"),
            "api_exited_fraction": num("api_exited_fraction"),
            "t_end": num("time"),
            "cohesive_acceleration": self.abscissa(point),
            "wall_time_s": wall_time_s,
        }

    def stored(self, names) -> None:
        """The points' results are in the sweep file: remove their runs' checkpoints
        (the rest of each run folder stays: inhaler.h5, figures, summary.json)."""
        import os

        from jaxdpi.cli import inhaler as cli_inhaler
        from jaxdpi.io.checkpoint import remove

        for name in names:
            remove(os.path.join(self._folder(name), cli_inhaler.CHECKPOINT))


def _short(point) -> str:
    return ", ".join(
        f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in point.items()
    )


PROBLEMS = {"microscale": MicroscaleProblem, "inhaler": InhalerProblem}


@dataclasses.dataclass
class Plan:
    """A validated sweep: the problem, its points and their groups."""

    problem: object
    points: list
    names: list
    groups: dict
    swept: list
    labels: list | None


def plan(cfg: dict, workdir=None) -> Plan:
    """Validate a resolved sweep configuration and lay out its points and groups.

    ``workdir``: the sweep's output folder, for problems whose points are whole runs
    with their own files (the inhaler)."""
    problem_name = cfg["sweep"]["problem"]
    if problem_name not in PROBLEMS:
        raise ValueError(f"sweep.problem: {problem_name!r}; choose from {sorted(PROBLEMS)}")
    cls = PROBLEMS[problem_name]
    problem = cls(cfg, workdir=workdir)
    grid = {k: v for k, v in cfg.get("grid", {}).items() if v is not None}
    rows = {k: v for k, v in cfg.get("list", {}).items() if v is not None}
    if cfg["sweep"].get("representatives") is not None and ("factor" in grid or "factor" in rows):
        raise ValueError("give either sweep.representatives or a factor axis, not both")
    foreign = sorted(set(grid) | (set(rows) - {"label"}))
    foreign = [a for a in foreign if hasattr(problem, "axes") and a not in problem.axes]
    if foreign:
        raise ValueError(
            f"axes {foreign} do not apply to the {problem_name} problem; "
            f"its axes: {sorted(problem.axes)}"
        )
    points = expand_points(grid, rows, problem.base_point(cfg))
    if not points:
        raise ValueError("the sweep has no points")
    problem.check(points)
    labels = [str(x) for x in rows["label"]] if "label" in rows else None
    groups = group_points(points, problem.layout_key)
    return Plan(problem, points, point_names(len(points)), groups, swept_axes(grid, rows), labels)


def run(cfg: dict, store, mesh=None, progress=True, log=print, workdir=None, jobs=1) -> dict:
    """Run (or resume) a sweep; ``store`` keeps finished points and group checkpoints.

    ``jobs`` > 1: run that many points at once as separate processes (problems whose
    points are whole runs of their own, i.e. the inhaler; a microscale group is already
    one batched call over its points), each stored as it finishes.

    ``store`` has ``finished() -> set of point names`` and ``write_points(names,
    points, results, group=k)`` (atomic; then it removes group ``k``'s checkpoint), and
    optionally ``checkpoint(k) -> path`` and ``drop_checkpoint(k)``
    (:class:`jaxdpi.io.sweep_results.SweepFile` has all four). Points already finished
    are skipped; the rest run group by group (one batched call each, sharded over
    ``mesh``). With ``checkpoint``, a group resumes from its checkpoint where an
    interrupted run left it (bit for bit: see :meth:`MicroscaleProblem.run_group`).

    Returns:
        {'ran': [point names], 'skipped': [point names], 'groups': int, 'wall_time_s'}.

    Raises:
        jaxdpi.runner.Interrupted: Ctrl-C; the finished groups and the running group's
            last checkpoint are kept, and the same call resumes.
    """
    import os

    p = plan(cfg, workdir=workdir)
    check_jobs(p.problem, jobs)
    if jobs > 1:
        return _run_parallel(p, store, jobs, log)
    done = store.finished()
    has_checkpoints = hasattr(store, "checkpoint")
    ran, skipped = [], []
    t0 = time.perf_counter()
    k = 0
    try:
        for k, (key, idx) in enumerate(p.groups.items()):
            todo = [i for i in idx if p.names[i] not in done]
            skipped += [p.names[i] for i in idx if p.names[i] in done]
            tag = f"[group {k + 1}/{len(p.groups)}]"
            if not todo:
                if has_checkpoints:  # left by a run stopped between storing and removing
                    store.drop_checkpoint(k)
                if hasattr(p.problem, "stored"):
                    p.problem.stored([p.names[i] for i in idx])
                log(f"{tag} {len(idx)} points finished earlier, skipped")
                continue
            ck = store.checkpoint(k) if has_checkpoints else None
            if ck is not None and os.path.exists(ck):
                log(f"{tag} resuming inside the group from {ck}")
            tg = time.perf_counter()
            results = p.problem.run_group(
                [p.points[i] for i in todo],
                mesh=mesh,
                progress=progress,
                label=tag,
                names=[p.names[i] for i in todo],
                checkpoint=ck,
            )
            names = [p.names[i] for i in todo]
            store.write_points(names, [p.points[i] for i in todo], results, group=k)
            if hasattr(p.problem, "stored"):
                p.problem.stored(names)
            ran += names
            what = p.problem.describe(key) if hasattr(p.problem, "describe") else str(key)
            log(f"{tag} {len(todo)} points ({what}) done in {time.perf_counter() - tg:.1f} s")
    except KeyboardInterrupt as inner:
        from jaxdpi.runner import Interrupted

        # ``inner`` is the runner's Interrupted (chunks run, last checkpoint) when Ctrl-C
        # came inside the group's impacts, a bare KeyboardInterrupt elsewhere (formation)
        where = inner.detail if isinstance(inner, Interrupted) else "interrupted"
        exc = Interrupted("sweep", k, len(p.groups), k)  # the sweep's chunks are groups
        exc.detail = (
            f"group {k + 1}/{len(p.groups)}: {where}; {len(store.finished())} finished "
            "points are saved"
        )
        raise exc from None
    return _summary(p, ran, skipped, t0)


def _summary(p: Plan, ran: list, skipped: list, t0: float) -> dict:
    """What :func:`run` returns."""
    return {
        "ran": ran,
        "skipped": skipped,
        "groups": len(p.groups),
        "wall_time_s": time.perf_counter() - t0,
    }


def check_jobs(problem, jobs) -> None:
    """Raise ValueError unless ``jobs`` (points run at once) suits ``problem``."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"--jobs: the points run at once must be an integer >= 1, got {jobs!r}")
    if jobs > 1 and not hasattr(problem, "run_parallel"):
        raise ValueError(
            f"--jobs {jobs}: the {problem.name} problem runs a group's points as one batched "
            "call (sharded over the devices); --jobs > 1 applies to problems whose points "
            "are separate runs (inhaler)"
        )


def _run_parallel(p: Plan, store, jobs: int, log) -> dict:
    """:func:`run` for problems with ``run_parallel`` (one point per group)."""
    done = store.finished()
    index = {
        name: k for k, idx in enumerate(p.groups.values()) for name in (p.names[i] for i in idx)
    }
    todo = [i for i in range(len(p.points)) if p.names[i] not in done]
    skipped = [p.names[i] for i in range(len(p.points)) if p.names[i] in done]
    if skipped:
        log(f"{len(skipped)} of {len(p.points)} points finished earlier, skipped")
    if hasattr(p.problem, "stored"):
        p.problem.stored(skipped)
    ran = []
    t0 = time.perf_counter()

    def on_done(name, point, result):
        store.write_points([name], [point], [result], group=index[name])
        if hasattr(p.problem, "stored"):
            p.problem.stored([name])
        ran.append(name)

    log(f"{len(todo)} points to run, {jobs} at once")
    try:
        p.problem.run_parallel(
            [p.points[i] for i in todo], [p.names[i] for i in todo], jobs, on_done, log=log
        )
    except KeyboardInterrupt:
        from jaxdpi.runner import Interrupted

        exc = Interrupted("sweep", len(ran), len(todo), len(ran))
        exc.detail = (
            f"{len(ran)} of {len(todo)} points run this call; the running points stopped at "
            f"their last checkpoint; {len(store.finished())} finished points are saved"
        )
        raise exc from None
    return _summary(p, ran, skipped, t0)


def table(points: list[dict], results: list[dict], axes: list[str]) -> dict:
    """Seed-averaged rows: {tuple of axis values (axes minus 'seed'): {'df_mean', 'df_std',
    'fpf_mean', 'fpf_std', 'n', 'cohesive_acceleration'}}."""
    keys = [a for a in axes if a != "seed"]
    rows: dict = {}
    for p, r in zip(points, results, strict=True):
        k = tuple(p.get("label", "") if a == "label" else p[a] for a in keys)
        rows.setdefault(k, []).append(r)
    out = {}
    for k, rs in rows.items():
        df = np.array([r["df"] for r in rs])
        fpf = np.array([r["fpf"] for r in rs])
        out[k] = {
            "df_mean": float(df.mean()),
            "df_std": float(df.std()),
            "fpf_mean": float(fpf.mean()),
            "fpf_std": float(fpf.std()),
            "n": len(rs),
            "cohesive_acceleration": float(rs[0]["cohesive_acceleration"]),
        }
    return out


def table_text(rows: dict, axes: list[str]) -> str:
    """Plain-text summary table of :func:`table` rows."""
    keys = [a for a in axes if a != "seed"]
    head = " ".join(f"{a:>12}" for a in keys)
    lines = [f"{head} {'a_coh m/s2':>11} {'DF mean':>8} {'DF std':>7} {'FPF mean':>8} {'n':>3}"]
    for k, r in rows.items():
        vals = " ".join(f"{v:>12}" if isinstance(v, str) else f"{v:12.4g}" for v in k)
        lines.append(
            f"{vals} {r['cohesive_acceleration']:11.4g} {r['df_mean']:8.3f} {r['df_std']:7.3f} "
            f"{r['fpf_mean']:8.3f} {r['n']:3d}"
        )
    return "\n".join(lines)


__all__ = [
    "AXES",
    "MicroscaleProblem",
    "cohesive_acceleration",
    "collapse_quality",
    "expand_points",
    "group_points",
    "max_cohesive_force",
    "monotone_fit",
    "plan",
    "run",
    "table",
    "table_text",
]
