"""Parameter sweeps (jaxdpi.sweep, jaxdpi sweep): points, groups, the collapse abscissa,
batched = single runs, resume, sharding over two devices, the CLI."""

import json
import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from jaxdpi import sweep
from jaxdpi.cli.main import main as cli
from jaxdpi.dem import DEMParams
from jaxdpi.io.sweep_results import SweepFile, read_sweep
from jaxdpi.runner import Interrupted

EXAMPLES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples")

TINY_IMPACT = {
    "min_after_contact": 10e-6,
    "max_time": 24e-6,
    "check_every": 4e-6,
    "settle_checks": 2,
}


# ------------------------------------------------------------------ points and groups
def test_grid_crosses_and_list_zips_then_both_cross():
    base = {"hamaker": 1e-19, "speed": 1.0, "seed": 0, "factor": 1}
    pts = sweep.expand_points(
        {"hamaker": [1e-20, 1e-19], "seed": [0, 1, 2]},
        {"api_diameter": [2e-6, 5e-6], "label": ["g1", "g2"]},
        base,
    )
    assert len(pts) == 2 * 2 * 3
    assert {(p["api_diameter"], p["hamaker"], p["seed"]) for p in pts} == {
        (d, a, s) for d in (2e-6, 5e-6) for a in (1e-20, 1e-19) for s in (0, 1, 2)
    }
    assert all(p["speed"] == 1.0 and isinstance(p["seed"], int) for p in pts)
    with pytest.raises(ValueError, match="hamakr"):
        sweep.expand_points({"hamakr": [1.0]}, {}, base)
    with pytest.raises(ValueError, match="equal lengths"):
        sweep.expand_points({}, {"hamaker": [1.0, 2.0], "speed": [1.0]}, base)
    with pytest.raises(ValueError, match="both"):
        sweep.expand_points({"speed": [1.0]}, {"speed": [1.0]}, base)


def test_points_are_grouped_by_layout_not_by_parameters():
    cfg = _cfg(
        grid={"hamaker": [1e-20, 1e-19], "speed": [0.5, 1.0], "s_min": [0.5e-9, 1e-9]},
        rows={
            "api_diameter": [5e-6, 5e-6, 2e-6],
            "api_density": [1520.0, 912.0, 1520.0],
            "factor": [3, 5, 101],
        },
        sweep_extra={"mass_fraction": 0.045},
    )
    p = sweep.plan(cfg)
    assert len(p.points) == 3 * 8
    # three layouts (N = 3, 5, 101 of 129, 215, 2020 API); Hamaker, speed and s_min
    # never split a group
    layouts = {p.problem.layout_key(q) for q in p.points}
    assert len(p.groups) == len(layouts) == 3
    for idx in p.groups.values():
        assert len({p.problem.layout_key(p.points[i]) for i in idx}) == 1
    assert {p.problem.spec(q).n_sim for q in p.points} == {43, 20}
    # the API count follows the mass fraction 0.045 (paper Table 6: "around 130 ... 2000")
    assert sorted({p.problem.spec(q).n_api for q in p.points}) == [129, 215, 2020]
    cfg["sweep"]["representatives"] = 43
    cfg["list"]["factor"] = None
    with pytest.raises(ValueError, match="representatives = 43 does not divide the 2020"):
        sweep.plan(cfg)


def test_a_factor_that_does_not_divide_the_api_count_names_the_point():
    cfg = _cfg(grid={"hamaker": [1e-19]}, sweep_extra={"mass_fraction": 0.045, "factor": 10})
    with pytest.raises(ValueError, match="api_diameter = 5e-06.*does not divide"):
        sweep.plan(cfg)


# ------------------------------------------------------------------ the abscissa
def _hamaker_sphere_sphere(a, s, r1, r2):
    # Hamaker (1937) sphere-sphere force, written out independently (PHYSICS.md sec. 3)
    return (
        a
        / 3.0
        * 2
        * r1
        * r2
        * (r1 + r2 + s)
        / (s**2 * (2 * r1 + 2 * r2 + s) ** 2)
        * (s * (2 * r1 + 2 * r2 + s) / ((r1 + r2 + s) ** 2 - (r1 - r2) ** 2) - 1) ** 2
    )


def test_cohesive_acceleration_is_the_saturated_hamaker_force_per_api_mass():
    params = DEMParams.create(hamaker=1e-19, s_min=1e-9)
    a = sweep.cohesive_acceleration(params, 70e-6, 5e-6, 1520.0)
    expected = _hamaker_sphere_sphere(1e-19, 1e-9, 35e-6, 2.5e-6) / (1520 * np.pi / 6 * 5e-6**3)
    assert a == pytest.approx(expected, rel=1e-12)
    # for a carrier much larger than the API it tends to A d / (12 s^2) per mass
    big = sweep.cohesive_acceleration(params, 1.0, 5e-6, 1520.0)
    limit = 1e-19 * 5e-6 / (12 * 1e-18) / (1520 * np.pi / 6 * 5e-6**3)
    assert big == pytest.approx(limit, rel=1e-3)
    # the scaling of the paper's abscissa, A / (rho d^2 s_min^2), within the R* correction
    half_s = sweep.cohesive_acceleration(
        DEMParams.create(hamaker=1e-19, s_min=0.5e-9), 1.0, 5e-6, 1520
    )
    assert half_s / big == pytest.approx(4.0, rel=1e-3)
    light = sweep.cohesive_acceleration(params, 1.0, 5e-6, 912.0)
    assert light / big == pytest.approx(1520 / 912, rel=1e-12)
    small = sweep.cohesive_acceleration(params, 1.0, 2e-6, 1520.0)
    assert small / big == pytest.approx(6.25, rel=1e-3)


# ------------------------------------------------------------------ the collapse measure
def test_monotone_fit_is_the_pool_adjacent_violators_solution():
    fit = sweep.monotone_fit([1, 2, 3, 4], [1.0, 3.0, 2.0, 4.0])
    np.testing.assert_allclose(fit, [1.0, 2.5, 2.5, 4.0])
    rng = np.random.default_rng(1)
    x, y = rng.uniform(size=40), rng.uniform(size=40)
    f = sweep.monotone_fit(x, y)
    assert np.all(np.diff(f[np.argsort(x)]) >= -1e-15)
    assert f.mean() == pytest.approx(y.mean())  # isotonic regression keeps the mean


def test_collapse_quality_tells_a_collapse_from_no_collapse():
    rng = np.random.default_rng(0)
    hamaker = np.tile(np.logspace(-21, -18, 7), 3)
    scale = np.repeat([1.0, 6.25, 4.0], 7)  # three groups: abscissa = A * scale
    abscissa = hamaker * scale
    curve = 1.0 / (1.0 + abscissa / 1e-20)
    noisy = curve + rng.normal(0, 0.005, curve.size)
    group = np.repeat(["a", "b", "c"], 7)
    good = sweep.collapse_quality(abscissa, noisy, group, hamaker)
    assert good["scatter"] < 0.01 < good["spread_at_equal_A"]
    assert good["ratio"] < 0.2
    # a response that depends on A only does not collapse on A * scale
    by_a = 1.0 / (1.0 + hamaker / 1e-20)
    bad = sweep.collapse_quality(abscissa, by_a, group, hamaker)
    assert bad["spread_at_equal_A"] == pytest.approx(0.0, abs=1e-12)
    assert bad["scatter"] > 0.05
    # where each curve crosses 1/2: at one abscissa when they collapse (1e-20, the noise
    # aside), and 6.25 apart (the scales' ratio) when the response follows A alone
    assert good["half_point_spread"] == pytest.approx(1.0, abs=0.05)
    assert good["half_points"]["a"] == pytest.approx(1e-20, rel=0.1)
    assert bad["half_point_spread"] == pytest.approx(6.25, rel=0.05)


def test_the_half_point_is_interpolated_in_log_abscissa_and_nan_if_never_reached():
    x = np.array([1e3, 1e4, 1e5])
    assert sweep.crossing(x, [1.0, 0.75, 0.25]) == pytest.approx(10**4.5)
    assert sweep.crossing(x[::-1], [0.25, 0.75, 1.0]) == pytest.approx(10**4.5)  # any order
    assert sweep.crossing(x, [1.0, 0.5, 0.0]) == pytest.approx(1e4)
    assert np.isnan(sweep.crossing(x, [1.0, 0.9, 0.8]))
    # two groups interleaved on a coarse grid: one monotone curve fits both (no scatter),
    # the half-points are a factor 2 apart
    q = sweep.collapse_quality(
        [1e3, 1e4, 1e5, 2e3, 2e4, 2e5], [1, 1, 0, 1, 1, 0], list("aaabbb"), [1, 2, 3] * 2
    )
    assert q["scatter"] == 0.0 and q["half_point_spread"] == pytest.approx(2.0)


def test_collapse_report_tests_the_ramp_rate_abscissa_on_inhaler_points():
    """Inhaler points carry their inlet ramp: the report adds a_coh / ramp (the paper's
    attempt), which collapses a response made to depend on it and not on a_coh alone."""
    points, results = [], []
    for label, scale, ramp in (("base", 1.0, 100.0), ("steep", 4.0, 400.0), ("slow", 1.0, 50.0)):
        for a in np.logspace(-21, -18, 7):
            x = a * scale * 1e23  # a_coh [m/s^2], proportional to A within a group
            df = 1.0 / (1.0 + x / ramp / 1e2)
            points.append({"label": label, "hamaker": a, "ramp": ramp})
            results.append({"cohesive_acceleration": x, "df": df, "fpf": df})
    report = sweep.collapse_report(sweep.collapse_curves(points, results))
    assert set(report["df"]) == {"A", "a_coh", "a_coh / ramp"}
    assert report["df"]["a_coh / ramp"]["scatter"] < 1e-12
    assert report["df"]["a_coh"]["scatter"] > 0.05
    micro = [{k: v for k, v in p.items() if k != "ramp"} for p in points]  # no ramps
    assert "a_coh / ramp" not in sweep.collapse_report(sweep.collapse_curves(micro, results))["df"]


def test_the_inhaler_table6_example_plans_five_groups_that_pass_the_checks(tmp_path):
    from jaxdpi.cli.sweep import resolve_config

    cfg = resolve_config(os.path.join(EXAMPLES, "sweep_table6_inhaler.toml"))
    p = sweep.plan(cfg, workdir=tmp_path)  # plan() checks every point's dose and params
    labels = sorted({q["label"] for q in p.points})
    assert len(labels) == 5 and len(p.points) == 30  # 5 groups x 6 Hamaker constants
    ramp = {q["label"]: p.problem.config(q)["gas"]["ramp_rate"] for q in p.points}
    assert ramp["5: ramp / 2"] == pytest.approx(ramp["2: base"] / 2, rel=1e-3)


# ------------------------------------------------------------------ resume (toy problem)
class _Toy:
    """A problem with instant closed-form results, to test the run loop and the file."""

    calls: list = []
    checkpoints: list = []

    def __init__(self, cfg, workdir=None):
        self.fail_after = cfg["sweep"].get("_fail_after")

    def base_point(self, cfg):
        return {"hamaker": 1e-19, "speed": 1.0, "seed": 0, "factor": 1, "s_min": 1e-9}

    def check(self, points):
        pass

    def layout_key(self, p):
        return ("toy", p["factor"])

    def run_group(self, points, mesh=None, progress=False, label=None, names=None, checkpoint=None):
        from jaxdpi.io import checkpoint as ckpt

        _Toy.calls.append(len(points))
        _Toy.checkpoints.append(checkpoint)
        ckpt.save(checkpoint, {"x": np.zeros(1)}, kind="toy", settings={})  # some progress
        if self.fail_after is not None and len(_Toy.calls) > self.fail_after:
            raise KeyboardInterrupt
        return [
            {
                "df": 1.0 / (1.0 + p["hamaker"] / 1e-20),
                "fpf": 0.5,
                "cohesive_acceleration": p["hamaker"],
            }
            for p in points
        ]


def test_an_interrupted_sweep_skips_stored_groups_and_keeps_the_running_checkpoint(
    tmp_path, monkeypatch
):
    monkeypatch.setitem(sweep.PROBLEMS, "toy", _Toy)
    cfg = {
        "sweep": {"problem": "toy", "_fail_after": 1},
        "grid": {"hamaker": [1e-20, 1e-19], "factor": [1, 5, 13]},
        "list": {},
    }
    store = SweepFile(tmp_path / "sweep.h5", "toy-config", "toy", sweep.plan(cfg).points)
    ck = tmp_path / "checkpoints"
    _Toy.calls, _Toy.checkpoints = [], []
    with pytest.raises(Interrupted) as exc:
        sweep.run(cfg, store, progress=False, log=lambda m: None)
    assert exc.value.detail == "group 2/3: interrupted; 2 finished points are saved"
    assert len(store.finished()) == 2  # the first group (factor 1) only
    # each group has its own checkpoint; the stored group's is removed, the running one's kept
    assert _Toy.checkpoints == [ck / "group_001.json", ck / "group_002.json"]
    assert sorted(p.name for p in ck.glob("*.json")) == ["group_002.json"]
    cfg["sweep"]["_fail_after"] = None
    _Toy.calls, _Toy.checkpoints = [], []
    info = sweep.run(cfg, store, progress=False, log=lambda m: None)
    assert _Toy.calls == [2, 2] and len(info["skipped"]) == 2 and len(info["ran"]) == 4
    assert _Toy.checkpoints == [ck / "group_002.json", ck / "group_003.json"]
    assert not ck.exists()  # every group is stored: no checkpoint left
    data = read_sweep(tmp_path / "sweep.h5")
    assert len(data["points"]) == 6
    for p, r in zip(data["points"], data["results"], strict=True):
        assert r["df"] == pytest.approx(1.0 / (1.0 + p["hamaker"] / 1e-20))
    with pytest.raises(ValueError, match="different sweep configuration"):
        SweepFile(tmp_path / "sweep.h5", "another-config", "toy")


# ------------------------------------------------------------------ the microscale problem
def _cfg(grid=None, rows=None, sweep_extra=None, impact=None):
    from jaxdpi.cli.sweep import resolve_config

    cfg = resolve_config(None)
    cfg["grid"] = {k: None for k in cfg["grid"]}
    cfg["grid"].update(grid or {})
    cfg["list"] = {k: None for k in cfg["list"]}
    cfg["list"].update(rows or {})
    cfg["sweep"].update(sweep_extra or {})
    cfg["impact"].update(impact or TINY_IMPACT)
    return cfg


CLI_SWEEP = (
    "[sweep]\nfactor = 13\n[grid]\nhamaker = [1e-20, 3e-19]\nspeed = [1.0]\n"
    "[impact]\nmin_after_contact = 10e-6\nmax_time = 24e-6\ncheck_every = 4e-6\n"
    "settle_checks = 2\n"
)


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """``jaxdpi sweep`` of two points (a batch of two), run once for the module."""
    import contextlib
    import io

    folder = tmp_path_factory.mktemp("sweep")
    cfg = folder / "s.toml"
    cfg.write_text(CLI_SWEEP)
    out = folder / "out"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = cli(["sweep", "--config", str(cfg), "--out", str(out), "--quiet"])
    return rc, buf.getvalue(), cfg, out


def test_cli_sweep_writes_results_table_and_figure_and_resumes(cli_run, capsys):
    rc, text, cfg, out = cli_run
    assert rc == 0
    assert "ran 2, skipped 0" in text
    assert (out / "sweep_hamaker.png").stat().st_size > 1000
    assert "hamaker" in (out / "summary.txt").read_text()
    data = read_sweep(out / "sweep.h5")
    assert data["swept"] == ["hamaker"]
    assert data["attrs"]["problem"] == "microscale"
    assert cli(["sweep", "--config", str(cfg), "--out", str(out), "--quiet"]) == 0
    assert "ran 0, skipped 2" in capsys.readouterr().out


def test_a_batched_group_equals_smaller_batches_of_its_points(cli_run):
    """Hamaker constants and speeds mixed in one compiled batch of four give each point
    exactly the DF and trajectory length it gets in the CLI's batch of two (the members
    of a batch are independent: no cross-talk through the batched neighbour lists,
    rebuilds or the stopping rule)."""
    _, _, _, out = cli_run
    alone = read_sweep(out / "sweep.h5")
    cfg = _cfg(grid={"hamaker": [1e-20, 3e-19], "speed": [0.6, 1.0]}, sweep_extra={"factor": 13})
    p = sweep.plan(cfg)
    assert len(p.groups) == 1
    batched = p.problem.run_group(p.points)
    for q, r in zip(alone["points"], alone["results"], strict=True):
        k = next(
            i
            for i, pt in enumerate(p.points)
            if (pt["hamaker"], pt["speed"]) == (q["hamaker"], 1.0)
        )
        for name in ("df", "fpf", "steps", "t_end"):
            assert batched[k][name] == r[name], name
    # weaker cohesion releases at least as much at the same speed and seed
    assert batched[0]["df"] >= batched[2]["df"] and batched[1]["df"] >= batched[3]["df"]
    assert batched[1]["df"] > 0


@pytest.mark.slow  # 63 s in a fresh subprocess (two forced devices compile everything anew)
def test_sharding_over_two_devices_gives_the_one_device_results():
    """Two CPU devices forced with XLA_FLAGS; three members (so one padding member) of
    mixed Hamaker constants, sharded and not, in one subprocess. The API positions are
    inserted, not formed (formation is not what is tested here)."""
    script = textwrap.dedent(
        """
        import json
        import jax, numpy as np
        assert len(jax.devices()) == 2, jax.devices()
        import jaxdpi
        from jaxdpi.dem import broadcast_params
        from jaxdpi.runner.shard import local_mesh
        from jaxdpi.scenarios.agglomerate import AgglomerateSpec, formation_params, insert_api
        from jaxdpi.scenarios.impact import ImpactSpec, run_impact_members, wall_impact_particles
        spec = AgglomerateSpec(n_api=130, factor=13)
        imp = ImpactSpec(min_after_contact=6e-6, max_time=12e-6, check_every=3e-6, settle_checks=2)
        rng = np.random.default_rng(0)
        api = insert_api(rng, spec.n_sim, spec.carrier_radius, spec.sim_api_radius, (0.0, 1e-9))
        members = [wall_impact_particles(spec, imp, api, 1.0)] * 3
        params = broadcast_params(formation_params(), 3, hamaker=[1e-21, 1e-19, 1e-18])
        keys = ("df", "steps", "t_end")
        rows = []
        for mesh in (None, local_mesh()):
            r = run_impact_members(
                spec, imp, members, [1.0] * 3, params, mesh=mesh, keep_positions=True
            )
            rows.append([r.df.tolist(), r.steps.tolist(), r.t_end.tolist(), r.final_x.tolist()])
        print(json.dumps(rows))
        """
    )
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    out = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=900
    )
    assert out.returncode == 0, out.stderr[-3000:]
    one, two = json.loads(out.stdout.strip().splitlines()[-1])
    assert one[:3] == two[:3]
    np.testing.assert_array_equal(np.asarray(one[3]), np.asarray(two[3]))
    assert np.asarray(one[3]).shape[0] == 3  # the padding member is dropped
    assert one[0][0] >= one[0][2]  # weaker cohesion releases at least as much


def test_cli_sweep_refuses_bad_configs_before_writing(tmp_path, capsys):
    out = tmp_path / "never"
    for text, message in [
        ("[grid]\nhamakr = [1e-19]\n", "did you mean 'hamaker'"),
        ("[grid]\nhamaker = [-1e-19]\n", "must be > 0"),
        ("[list]\nhamaker = [1e-19, 2e-19]\nspeed = [1.0]\n", "equal lengths"),
        ("[sweep]\ntest = 'wall_30'\n", "one of"),
    ]:
        cfg = tmp_path / "bad.toml"
        cfg.write_text(text)
        assert cli(["sweep", "--config", str(cfg), "--out", str(out)]) == 2
        assert message in capsys.readouterr().err
    assert not out.exists()


# ------------------------------------------------------------------ the inhaler problem
def _inhaler_cfg(text):
    import tomllib

    from jaxdpi.cli import config
    from jaxdpi.cli.sweep import schema

    return config.resolve(tomllib.loads(text), schema("inhaler"))


def test_inhaler_points_map_the_axes_onto_the_inhaler_configuration(tmp_path):
    cfg = _inhaler_cfg(
        '[sweep]\nproblem = "inhaler"\nmass_fraction = 0.045\n'
        "[list]\nramp = [150.0, 75.0]\n[grid]\nhamaker = [1e-20, 1e-19]\nseed = [0, 1]\n"
        "[dose]\nfactor = 3\n"
    )
    p = sweep.plan(cfg, workdir=tmp_path)
    assert len(p.points) == 8 and len(p.groups) == 8  # coupled runs are one per group
    c = p.problem.config(p.points[-1])
    assert c["gas"]["ramp_rate"] == 75.0 and c["params"]["hamaker"] == 1e-19
    assert c["run"]["seed"] == 1 and c["dose"]["mass_fraction"] == 0.045
    # the count the mass fraction gives (129 of 5 um at 0.045), written explicitly: the
    # point runs from its TOML, where an unset count would read back as the default 130
    assert c["dose"]["api_per_carrier"] == 129
    from jaxdpi.cli import config as cli_config
    from jaxdpi.cli import inhaler as cli_inhaler

    text = cli_config.to_toml(c, cli_inhaler.schema(), comments=False)
    (tmp_path / "point.toml").write_text(text)
    reread = cli_config.load(str(tmp_path / "point.toml"), cli_inhaler.schema())
    assert reread["dose"]["api_per_carrier"] == 129
    # the abscissa is the real material's (the paper's), not the softened law's
    assert p.problem.abscissa(p.points[-1]) == pytest.approx(
        sweep.cohesive_acceleration(DEMParams.create(hamaker=1e-19), 70e-6, 5e-6, 1520.0)
    )
    with pytest.raises(ValueError, match="unknown key 'speed' in \\[grid\\]"):
        _inhaler_cfg('[sweep]\nproblem = "inhaler"\n[grid]\nspeed = [1.0]\n')
    unchecked = dict(cfg, grid={"speed": [1.0]}, list={})  # a library user's own dict
    with pytest.raises(ValueError, match="do not apply to the inhaler"):
        sweep.plan(unchecked, workdir=tmp_path)
    bad = _inhaler_cfg(
        '[sweep]\nproblem = "inhaler"\nmass_fraction = 0.045\n[grid]\nfactor = [10]\n'
    )
    with pytest.raises(ValueError, match="sweep point 0"):
        sweep.plan(bad, workdir=tmp_path)


def test_inhaler_points_run_through_the_inhaler_command_and_resume_inside(tmp_path, monkeypatch):
    """The plumbing (per-point config, --resume when the point has a checkpoint, the
    summary read back); the inhaler run itself is replaced by a recorder here and run
    for real by the slow test below and the inhaler notebook."""
    from jaxdpi.cli import inhaler as cli_inhaler

    calls = []

    def fake_main(args):
        calls.append(args)
        import tomllib

        cfg = tomllib.loads(open(args.config).read())
        os.makedirs(args.out, exist_ok=True)
        a = cfg["params"]["hamaker"]
        summary = {"df_exit": a * 1e19, "fpf_exit": None, "carrier_exited_fraction": 0.5}
        with open(os.path.join(args.out, "summary.json"), "w") as fh:
            json.dump(summary, fh)
        open(os.path.join(args.out, cli_inhaler.CHECKPOINT), "w").close()
        return 0

    monkeypatch.setattr(cli_inhaler, "main", fake_main)
    cfg = _inhaler_cfg('[sweep]\nproblem = "inhaler"\n[grid]\nhamaker = [1e-20, 1e-19]\n')
    p = sweep.plan(cfg, workdir=tmp_path)
    names = p.names
    r = p.problem.run_group(p.points, names=names)
    assert [x["df"] for x in r] == [pytest.approx(0.1), pytest.approx(1.0)]
    assert np.isnan(r[0]["fpf"]) and r[0]["carrier_exited_fraction"] == 0.5
    assert [c.resume for c in calls] == [False, False]
    assert (tmp_path / "points" / f"{names[0]}.toml").exists()
    p.problem.run_group(p.points[:1], names=names[:1])
    assert calls[-1].resume is True and calls[-1].out.endswith(names[0])
    # a changed sweep rewrites the point's configuration, so that the inhaler's own
    # header check refuses the stale checkpoint instead of resuming the old run
    changed = _inhaler_cfg('[sweep]\nproblem = "inhaler"\n[grid]\nhamaker = [3e-20]\n')
    q = sweep.plan(changed, workdir=tmp_path)
    q.problem.run_group(q.points, names=names[:1])
    assert "hamaker = 3e-20" in (tmp_path / "points" / f"{names[0]}.toml").read_text()
    assert calls[-1].resume is True  # the checkpoint is there: the inhaler run checks it
    # once the points are in sweep.h5, their runs' checkpoints go; the run folders stay
    p.problem.stored(names)
    for name in names:
        assert not (tmp_path / "points" / name / cli_inhaler.CHECKPOINT).exists()
        assert (tmp_path / "points" / name / "summary.json").exists()


@pytest.mark.slow
@pytest.mark.parametrize("jobs", [1, 2])
def test_inhaler_sweep_of_two_tiny_runs(tmp_path, capsys, jobs):
    """Two real 3-carrier, 0.1 ms coupled runs through `jaxdpi sweep` (about 3 min), one
    after the other in this process or as two processes at once."""
    cfg = tmp_path / "s.toml"
    cfg.write_text(
        '[sweep]\nproblem = "inhaler"\n[grid]\nhamaker = [1e-20, 1e-19]\n'
        "[dose]\nn_carriers = 3\n[run]\nend_time = 1e-4\noutput_interval = 5e-5\n"
        "settle_time = 2e-4\n"
    )
    out = tmp_path / "out"
    argv = ["sweep", "--config", str(cfg), "--out", str(out), "--quiet", "--jobs", str(jobs)]
    assert cli(argv) == 0
    data = read_sweep(out / "sweep.h5")
    assert len(data["points"]) == 2
    for r in data["results"]:
        assert 0 <= r["carrier_exited_fraction"] <= 1
    assert (out / "points" / "p00001" / "inhaler.h5").exists()
    assert not (out / "points" / "p00001" / "checkpoint.json").exists()  # stored: removed


# A stand-in for one point's `jaxdpi inhaler` process (the real one is the slow test's):
# holds for HOLD seconds (3e-19 J: 60 s), stops with a checkpoint on SIGINT (exit 130) as
# the inhaler command does, and writes a summary and its [start, end, resumed] times.
FAKE_RUN = """
import json, os, signal, sys, time, tomllib
cfg_path, folder, resumed = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
a = tomllib.loads(open(cfg_path).read())["params"]["hamaker"]
os.makedirs(folder, exist_ok=True)
stop = []
signal.signal(signal.SIGINT, lambda *_: stop.append(1))
t0, hold = time.time(), (60.0 if a > 2e-19 and not resumed else 0.4)
while time.time() - t0 < hold:
    if stop:
        open(os.path.join(folder, "checkpoint.json"), "w").write("{}")
        sys.exit(130)
    time.sleep(0.01)
json.dump({"df_exit": a * 1e19, "time": 0.01}, open(os.path.join(folder, "summary.json"), "w"))
json.dump([t0, time.time(), resumed], open(os.path.join(folder, "span.json"), "w"))
"""


def _fake_command(cfg_path, folder, resume):
    return [sys.executable, "-c", FAKE_RUN, cfg_path, folder, "1" if resume else "0"]


def test_parallel_inhaler_points_overlap_are_stored_as_they_finish_and_stop_on_term(
    tmp_path, monkeypatch
):
    """--jobs 2: two point processes at once, each stored by this process as it finishes;
    SIGTERM (as Ctrl-C) stops the running point at a checkpoint and keeps the stored ones,
    and the rerun resumes that point and skips the rest."""
    import signal
    import threading

    from jaxdpi.cli import config
    from jaxdpi.cli.sweep import schema

    monkeypatch.setattr(sweep.InhalerProblem, "command", staticmethod(_fake_command))
    cfg = _inhaler_cfg('[sweep]\nproblem = "inhaler"\n[grid]\nhamaker = [1e-20, 3e-20, 3e-19]\n')
    text = config.to_toml(cfg, schema("inhaler"), comments=False)
    p = sweep.plan(cfg, workdir=tmp_path)
    store = SweepFile(tmp_path / "sweep.h5", text, "inhaler", p.points, p.swept)
    timer = threading.Timer(3.0, lambda: os.kill(os.getpid(), signal.SIGTERM))
    timer.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(Interrupted) as exc:
            sweep.run(cfg, store, progress=False, log=lambda m: None, workdir=tmp_path, jobs=2)
    finally:
        timer.cancel()
    assert time.perf_counter() - t0 < 30  # the 60 s point was stopped, not waited for
    assert "2 finished points are saved" in exc.value.detail
    assert store.finished() == {"p00000", "p00001"}
    spans = [json.load(open(tmp_path / "points" / n / "span.json")) for n in ("p00000", "p00001")]
    assert spans[0][0] < spans[1][1] and spans[1][0] < spans[0][1]  # they ran at once
    assert (tmp_path / "points" / "p00002" / "checkpoint.json").exists()
    assert not (tmp_path / "points" / "p00000" / "checkpoint.json").exists()
    info = sweep.run(cfg, store, progress=False, log=lambda m: None, workdir=tmp_path, jobs=2)
    assert info["ran"] == ["p00002"] and len(info["skipped"]) == 2
    assert json.load(open(tmp_path / "points" / "p00002" / "span.json"))[2] is True  # resumed
    data = read_sweep(tmp_path / "sweep.h5")
    assert [r["df"] for r in data["results"]] == pytest.approx([0.1, 0.3, 3.0])


def test_jobs_are_checked_against_the_problem():
    with pytest.raises(ValueError, match="--jobs 2: the microscale problem runs"):
        sweep.check_jobs(sweep.MicroscaleProblem.__new__(sweep.MicroscaleProblem), 2)
    with pytest.raises(ValueError, match="integer >= 1, got 0"):
        sweep.check_jobs(sweep.InhalerProblem.__new__(sweep.InhalerProblem), 0)
    sweep.check_jobs(sweep.InhalerProblem.__new__(sweep.InhalerProblem), 4)


def test_a_results_file_resumes_past_added_keys_only_when_told(tmp_path):
    """A configuration that gained an option since the file was written (the schema grew)
    is refused unless accepted, then recorded; any changed value is refused naming it."""
    from jaxdpi.io.sweep_results import config_changes

    old = '[params]\nhamaker = 1e-19\n[coupling]\ndrag_law = "wen_yu"\n'
    new = old + 'new_option = "auto"\n'
    assert config_changes(old, new) == (["coupling.new_option = 'auto'"], [])
    SweepFile(tmp_path / "sweep.h5", old, "toy")
    with pytest.raises(ValueError, match=r"lacks keys added .*coupling.new_option = 'auto'"):
        SweepFile(tmp_path / "sweep.h5", new, "toy")
    SweepFile(tmp_path / "sweep.h5", new, "toy", accept_added_keys=True)
    SweepFile(tmp_path / "sweep.h5", new, "toy", accept_added_keys=True)  # recorded once
    attrs = read_sweep(tmp_path / "sweep.h5")["attrs"]
    (entry,) = json.loads(attrs["config_additions"])
    assert entry["keys"] == ["coupling.new_option = 'auto'"] and entry["finished_before"] == 0
    changed = new.replace("1e-19", "2e-19")
    with pytest.raises(ValueError, match=r"params.hamaker: 1e-19 -> 2e-19"):
        SweepFile(tmp_path / "sweep.h5", changed, "toy", accept_added_keys=True)


def test_a_failed_parallel_point_names_its_log_and_keeps_the_others(tmp_path, monkeypatch):
    def command(cfg_path, folder, resume):
        if "p00000" in folder:
            return [sys.executable, "-c", "import sys; print('bad point'); sys.exit(3)"]
        return _fake_command(cfg_path, folder, resume)

    monkeypatch.setattr(sweep.InhalerProblem, "command", staticmethod(command))
    cfg = _inhaler_cfg('[sweep]\nproblem = "inhaler"\n[grid]\nhamaker = [1e-20, 3e-20]\n')
    p = sweep.plan(cfg, workdir=tmp_path)
    done = []
    with pytest.raises(RuntimeError, match=r"p00000 \(exit 3, see .*p00000.log\) failed"):
        p.problem.run_parallel(p.points, p.names, 2, lambda n, *_: done.append(n), log=print)
    assert done == ["p00001"]
    assert (tmp_path / "points" / "p00000.log").read_text().strip() == "bad point"
