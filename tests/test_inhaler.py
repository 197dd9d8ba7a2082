"""The inhaler run: exit bookkeeping, summaries, API conservation, configs and CLI errors."""

import tomllib
from pathlib import Path

import equinox as eqx
import jax
import numpy as np
import pytest

from jaxdpi import cfd
from jaxdpi.cli import config, main
from jaxdpi.cli import inhaler as inh_cli
from jaxdpi.dem import DEMConfig, DEMParams, Simulation, make_particles
from jaxdpi.geometry import ScreenHalerGeometry
from jaxdpi.scenarios import inhaler as inh

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
RC, RA = 35e-6, 2.5e-6


def _scene():
    """Carrier + 2 API crossing the outlet together, a lone API crossing, a carrier still
    in the tube with an API, and a lone API already past the end of the DEM domain."""
    g = ScreenHalerGeometry()
    z = 1e-3
    touch = RC + RA - 1e-9
    x = [
        [-1e-3, 0, z],  # 0 carrier, crossed
        [-1e-3 + touch, 0, z],  # 1 API on it
        [-1e-3, touch, z],  # 2 API on it
        [-0.5e-3, 1e-3, z],  # 3 lone API, crossed
        [10e-3, 0, z],  # 4 carrier inside
        [10e-3, 0, z + touch],  # 5 API on it
        [-6e-3, -1e-3, z],  # 6 lone API past the DEM exit
    ]
    species = [0, 1, 1, 1, 0, 1, 1]
    radius = [RC if s == 0 else RA for s in species]
    weight = [1, 10, 10, 10, 1, 10, 10]
    p = make_particles(x=x, radius=radius, density=1520.0, species=species, weight=weight)
    walls = g.dem_walls()
    dem_params = DEMParams.create(gravity=(0, 0, 0))
    sim = Simulation(p, dem_params, walls=walls, config=DEMConfig(), dt=1e-9)
    gas = cfd.screen_haler(0.875e-3, peak_flow_lpm=70.0)
    setup = inh.build_setup(gas, dem_params, DEMConfig(), walls, 2e-8)
    state = eqx.filter_jit(inh.init_state)(setup, sim.init_state(), p.weight)
    rec = inh.Recorder(outlet_x=g.outlet_x, exit_x=g.dem_exit_x)
    return setup, state, rec, walls


def test_exit_records_clusters_and_removal():
    setup, state, rec, walls = _scene()
    record = jax.jit(inh.record, static_argnums=1)
    out = record(state, rec)
    t = float(state.coupled.dem.time)
    exit_time = np.asarray(out.exit_time)
    crossed = np.isfinite(exit_time)
    np.testing.assert_array_equal(crossed, [1, 1, 1, 1, 0, 0, 1])
    assert np.all(exit_time[crossed] == t)
    # API on the carrier left attached; the lone ones detached and fine (5 um singlets).
    np.testing.assert_array_equal(np.asarray(out.exit_detached)[[1, 2, 3, 6]], [0, 0, 1, 1])
    np.testing.assert_array_equal(np.asarray(out.exit_fine)[[1, 2, 3, 6]], [0, 0, 1, 1])
    np.testing.assert_array_equal(np.asarray(out.exit_members)[[1, 2, 3]], [2, 2, 1])
    # Past the DEM domain: removed and frozen; the others untouched.
    active = np.asarray(out.coupled.dem.particles.active)
    np.testing.assert_array_equal(active, [1, 1, 1, 1, 1, 1, 0])
    assert np.all(np.asarray(out.coupled.dem.particles.v)[6] == 0)
    # Detachment is recorded once, with its position.
    np.testing.assert_array_equal(np.isfinite(np.asarray(out.detach_time)), [0, 0, 0, 1, 0, 0, 1])
    again = record(out, rec)
    np.testing.assert_array_equal(np.asarray(again.exit_time), exit_time)
    assert float(np.asarray(again.detach_x)[3]) == pytest.approx(-0.5e-3)

    summary = inh.exit_summary(out)
    # Exited API primaries: 4 x 10; detached 2 x 10.
    assert summary["api_exited_fraction"] == pytest.approx(40 / 50)
    assert summary["df_exit"] == pytest.approx(0.5)
    assert summary["fpf_exit"] == pytest.approx(0.5)
    assert summary["df_dose"] == pytest.approx(20 / 50)
    assert summary["carrier_exited_fraction"] == pytest.approx(0.5)
    balance = inh.api_balance(out, walls)
    assert balance["dose"] == 50 and balance["exited"] == 40 and balance["error"] == 0
    sizes = inh.released_cluster_sizes(out)
    assert sizes[0] == pytest.approx(1.0)
    cum = inh.cumulative_df_by_distance(out, 39e-3, [38e-3, 40e-3, 46e-3])
    np.testing.assert_allclose(cum, [0.0, 0.2, 0.4])


def test_dpm_parcels_are_sized_by_their_primaries_at_exit():
    """API parcels of N = 8 primaries of 5 um (simulated as 10 um spheres, weight 1): a lone
    parcel leaves as 8 fine singlets, two touching parcels as a 16-primary cluster (6.3 um
    of primaries: not fine). With the spheres' own size no parcel could ever be fine (the
    DPM's FPF would be 0 at every N, against the paper's Fig. 6a; metrics module doc)."""
    g = ScreenHalerGeometry()
    z, ra = 1e-3, RA * 8 ** (1 / 3)
    x = [
        [-0.5e-3, 1e-3, z],  # lone parcel, crossed
        [-1e-3, -1e-3, z],  # two touching parcels, crossed
        [-1e-3 + 2 * ra - 1e-9, -1e-3, z],
        [10e-3, 0, z],  # a carrier parcel inside (the dose needs one)
    ]
    species = [1, 1, 1, 0]
    radius = [ra, ra, ra, RC * 8 ** (1 / 3)]
    primaries = np.array([8.0, 8.0, 8.0, 8.0])
    p = make_particles(x=x, radius=radius, density=1520.0, species=species, weight=[1] * 4)
    walls = g.dem_walls()
    dem_params = DEMParams.create(gravity=(0, 0, 0))
    sim = Simulation(p, dem_params, walls=walls, config=DEMConfig(), dt=1e-9)
    gas = cfd.screen_haler(0.875e-3, peak_flow_lpm=70.0)
    setup = inh.build_setup(gas, dem_params, DEMConfig(), walls, 2e-8)
    state = eqx.filter_jit(inh.init_state)(setup, sim.init_state(), primaries)
    out = jax.jit(inh.record, static_argnums=1)(
        state, inh.Recorder(outlet_x=g.outlet_x, exit_x=g.dem_exit_x)
    )
    np.testing.assert_array_equal(np.asarray(out.exit_detached)[:3], [1, 1, 1])
    np.testing.assert_array_equal(np.asarray(out.exit_fine)[:3], [1, 0, 0])
    summary = inh.exit_summary(out)
    assert summary["df_exit"] == pytest.approx(1.0)
    assert summary["fpf_exit"] == pytest.approx(1 / 3)


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("inhaler*.toml")), ids=lambda p: p.name)
def test_example_configs_pass_the_schema_and_build_their_dose(path):
    user = tomllib.loads(path.read_text())
    cfg = config.resolve(user, inh_cli.schema())
    for section, keys in inh_cli.schema().items():
        for k in keys:
            cfg[section].setdefault(k, None)
    dose = inh_cli._dose(cfg)
    assert dose.carrier_entities >= 1 and dose.api_entities >= 1


def test_paper_table4_counts_from_the_shipped_configs():
    counts = {}
    for name in ("full", "N10", "N26", "parcel8"):
        user = tomllib.loads((EXAMPLES / f"inhaler_paper_{name}.toml").read_text())
        cfg = config.resolve(user, inh_cli.schema())
        for section, keys in inh_cli.schema().items():
            for k in keys:
                cfg[section].setdefault(k, None)
        d = inh_cli._dose(cfg)
        counts[name] = (d.carrier_entities, d.api_entities)
    # Paper Table 4 (2 significant figures).
    assert counts["full"][0] == pytest.approx(1.3e4, rel=0.05)
    assert counts["full"][1] == pytest.approx(1.7e6, rel=0.05)
    assert counts["N10"] == (counts["full"][0], pytest.approx(1.7e5, rel=0.05))
    assert counts["N26"][1] == pytest.approx(6.5e4, rel=0.05)
    assert counts["parcel8"][0] == pytest.approx(1.6e3, rel=0.05)


@pytest.mark.parametrize(
    "toml,text",
    [
        ("[dose]\nfactr = 10\n", "did you mean 'factor'"),
        ("[dose]\nfactor = 7\n", "does not divide"),
        ("[params]\nhamaker = -1.0\n", "hamaker"),
        ("[run]\nend_time = 'long'\n", "end_time"),
    ],
)
def test_config_mistakes_are_one_line_and_write_nothing(tmp_path, capsys, toml, text):
    bad = tmp_path / "c.toml"
    bad.write_text(toml)
    out = tmp_path / "o"
    code = main(["inhaler", "--config", str(bad), "--out", str(out)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text in err[0]
    assert not out.exists()


def test_print_config_round_trips(capsys):
    assert main(["inhaler", "--print-config"]) == 0
    text = capsys.readouterr().out
    cfg = tomllib.loads(text)
    assert cfg["dose"]["factor"] == 10 and cfg["coupling"]["drag_law"] == "wen_yu"
    assert text == (EXAMPLES / "inhaler.toml").read_text()


def _fake_run(folder, method, factor, df, fpf):
    """A finished run's files as `jaxdpi inhaler` writes them (results + summary)."""
    import json

    from jaxdpi.io import inhaler_results

    folder.mkdir()
    n = 3
    zeros = np.zeros(n)
    toml = f'[dose]\nmethod = "{method}"\nfactor = {factor}\n'
    inhaler_results.write_results(
        folder / "inhaler.h5",
        attrs={"config_toml": toml, "finished": True},
        particles={
            "pid": np.arange(n),
            "species": np.array([0, 1, 1]),
            "radius": np.array([RC, RA, RA]),
            "primaries": np.array([1.0, factor, factor]),
            "agglomerate": zeros,
        },
        exits={
            "exit_time": zeros,
            "exit_position": np.zeros((n, 3)),
            "exit_detached": zeros.astype(bool),
            "exit_fine": zeros.astype(bool),
            "exit_members": zeros.astype(int),
            "detach_time": np.full(n, np.inf),
            "detach_x": np.full(n, np.nan),
        },
        series={"time": np.array([0.0])},
        frames={"x": np.zeros((1, n, 3)), "time": np.array([0.0])},
        summary={"df_exit": df, "fpf_exit": fpf},
    )
    (folder / "summary.json").write_text(json.dumps({"df_exit": df, "fpf_exit": fpf}))


def test_compare_draws_the_fig6_chart_of_finished_runs(tmp_path, capsys):
    _fake_run(tmp_path / "a", "full", 1, 0.42, 0.31)
    _fake_run(tmp_path / "b", "representative", 10, 0.35, 0.30)
    out = tmp_path / "cmp"
    assert (
        main(["inhaler", "--compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out)])
        == 0
    )
    assert (out / "fig6_comparison.png").stat().st_size > 1000
    assert "full N=1, representative N=10" in capsys.readouterr().out
    assert main(["inhaler", "--compare", str(tmp_path / "none"), "--out", str(out)]) == 2


def test_runs_with_one_label_are_pooled_into_mean_and_sample_std():
    from jaxdpi.plot.inhaler import grouped_runs

    summaries = [
        {"fpf_exit": 0.2, "df_exit": 0.5},
        {"fpf_exit": 0.4, "df_exit": None},  # nothing left in this run: no DF
        {"fpf_exit": 0.9, "df_exit": 0.8},
    ]
    g = grouped_runs(["N=10", "N=10", "full"], summaries)
    assert list(g) == ["N=10", "full"]
    assert g["N=10"]["n"] == 2 and g["full"]["n"] == 1
    assert g["N=10"]["fpf_exit"] == pytest.approx(0.3)
    assert g["N=10"]["fpf_exit_std"] == pytest.approx(np.std([0.2, 0.4], ddof=1))
    assert g["N=10"]["df_exit"] == 0.5 and np.isnan(g["N=10"]["df_exit_std"])
    assert g["full"]["df_exit_values"] == [0.8]


def test_summary_json_is_strict():
    import json

    safe = inh_cli._json_safe({"df_exit": float("nan"), "b": {"x": float("inf"), "y": 1.5}})
    assert json.loads(json.dumps(safe, allow_nan=False)) == {
        "df_exit": None,
        "b": {"x": None, "y": 1.5},
    }


@pytest.mark.slow
def test_coupled_steps_split_into_blocks_give_the_same_state():
    """The inhaler advances an output in blocks (``runner.dem.advance_regrowing``), which
    is only safe because a coupling step is a function of the state alone: two steps in
    one ``scan`` equal two one-step calls, every array bit for bit. (Slow: two coupled
    compilations: 2 min at load 4, 10 min niced beside two inhaler runs.)"""
    setup, state, rec, _ = _scene()
    advance = eqx.filter_jit(lambda s, m: inh.advance(setup, rec, s, m))
    whole = eqx.filter(advance(state, 2), eqx.is_array)
    blocks = eqx.filter(advance(advance(state, 1), 1), eqx.is_array)
    for a, b in zip(jax.tree.leaves(whole), jax.tree.leaves(blocks), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert int(whole.coupled.dem.step) > int(state.coupled.dem.step)
