"""Self-describing HDF5 (issue 10): units and axes on every dataset (microscale, sweep,
gas, inhaler files), provenance, the stored order of gas arrays, physical time in the
particle XDMF, atomic file writes.

The microscale path is driven through :func:`jaxdpi.scenarios.microscale.run_sweep` with
formation and impacts replaced by stand-ins: what is under test is what the sweep writes,
not the DEM (covered by test_impact.py and test_microscale_cli.py).
"""

import json
import tomllib
import xml.etree.ElementTree as ET

import h5py
import jax
import numpy as np
import pytest

import jaxdpi
from jaxdpi.io import hdf5_fields, inhaler_results, xdmf_fields
from jaxdpi.io.atomic import atomic_write_file
from jaxdpi.io.describe import dataset
from jaxdpi.io.hdf5_results import read_results
from jaxdpi.scenarios import microscale
from jaxdpi.scenarios.agglomerate import Formed
from jaxdpi.scenarios.impact import ImpactResult


def datasets(path):
    """{name: (shape, units, axes list)} of every dataset in an HDF5 file."""
    out = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            axes = obj.attrs.get("axes")
            names = None if axes is None else (axes.split(",") if axes else [])
            out[name] = (obj.shape, obj.attrs.get("units"), names)

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return out


def assert_described(path):
    found = datasets(path)
    assert found, f"{path} holds no datasets"
    for name, (shape, units, axes) in found.items():
        assert isinstance(units, str) and units, f"{name}: no units"
        assert axes is not None, f"{name}: no axes"
        assert len(axes) == len(shape), f"{name}: axes {axes} for shape {shape}"
        assert all(a.strip() == a and a for a in axes), f"{name}: axes {axes}"
    return found


def assert_provenance(attrs):
    d = jax.devices()[0]
    assert attrs["jaxdpi_version"] == jaxdpi.__version__
    assert attrs["jax_version"] == jax.__version__
    assert attrs["device"] == f"{d.platform}/{d.device_kind}"


# ------------------------------------------------------------------ microscale results.h5
S, V = 2, 3  # seeds, speeds
T_END = np.array([3.1e-5, 4.7e-5, 8.0e-5, 2.9e-5, 6.6e-5, 8.0e-5])  # (S*V,) s, seed-major


def fake_form(spec, seeds, params=None, **kw):
    rng = np.random.default_rng(0)
    x = rng.normal(size=(len(seeds), spec.n_sim, 3)) * spec.carrier_radius
    return Formed(api_positions=x, **{f: None for f in Formed._fields if f != "api_positions"})


def fake_impacts(spec, imp, api, speeds, params, api_b=None, keep_positions=False, **kw):
    b = api.shape[0] * len(speeds)
    n = (1 if api_b is None else 2) * (spec.n_sim + 1)
    z = np.zeros(b)
    return ImpactResult(
        df=z + 0.5,
        fpf=z + 0.25,
        size_fraction=np.full((b, 4), 0.25),
        n_clusters=np.ones(b, int),
        settled=np.ones(b, bool),
        t_settled=T_END - 1e-6,
        t_end=T_END,
        steps=np.full(b, 100),
        seed=np.repeat(np.arange(api.shape[0]), len(speeds)),
        speed=np.tile(np.asarray(speeds), api.shape[0]),
        final_x=np.zeros((b, n, 3)) if keep_positions else None,
    )


@pytest.fixture
def sweep_out(tmp_path, monkeypatch):
    monkeypatch.setattr(microscale, "form_agglomerates", fake_form)
    monkeypatch.setattr(microscale, "run_impacts", fake_impacts)
    cfg = microscale.merge(
        microscale.QUICK,
        {"sweep": {"speeds": [0.25, 0.5, 1.0], "seeds": S}, "output": {"frames": True}},
    )
    microscale.run_sweep(cfg, tmp_path, progress=False, log=lambda *a: None)
    return tmp_path


def test_microscale_results_describe_every_dataset(sweep_out):
    path = sweep_out / "results.h5"
    found = assert_described(path)
    p = "points/wall_90_N13_representative/"
    assert found[p + "df"][1:] == ("1", ["seed", "speed"])
    assert found[p + "speed"][1:] == ("m/s", ["speed"])
    assert found[p + "t_end"][1:] == ("s", ["seed", "speed"])
    assert found[p + "api_positions"][1:] == ("m", ["seed", "api", "xyz"])
    assert found[p + "frames/x"][1:] == ("m", ["frame", "particle", "xyz"])
    assert found["params/hamaker"][1:] == ("J", [])
    assert found["params/young"][1:] == ("Pa", ["species"])
    with h5py.File(path) as f:
        assert_provenance(f.attrs)
        assert tomllib.loads(f.attrs["config_toml"])["output"]["frames"] is True
        np.testing.assert_array_equal(f[p + "frames/time"][()], T_END)
    r = read_results(path)["wall_90_N13_representative"]  # the reader works as before
    assert r["df"].shape == (S, V) and "frames" not in r


def test_microscale_xdmf_steps_through_runs_named_after_them(sweep_out):
    """Microscale frames are end states of separate runs whose end times may coincide
    (ParaView would merge equal Times into one step), so Time is the frame index, the
    grids carry the run's name and frames/time holds the physical end times."""
    root = ET.parse(sweep_out / "wall_90_N13_representative.xdmf").getroot()
    times = [float(t.get("Value")) for t in root.iter("Time")]
    assert times == list(range(S * 3))
    names = [g.get("Name") for g in root.iter("Grid") if g.get("GridType") == "Uniform"]
    assert names == [f"seed{s}_v{v:g}" for s in range(S) for v in (0.25, 0.5, 1.0)]


def test_unknown_point_dataset_is_refused(tmp_path):
    from jaxdpi.io.hdf5_results import ResultsFile

    f = ResultsFile(tmp_path / "r.h5", "a = 1\n")
    with pytest.raises(ValueError, match="'dff' has no units"):
        f.write_point("p", {"dff": np.zeros((1, 1))}, {})
    with pytest.raises(ValueError, match="axes"):
        f.write_point("p", {"df": np.zeros(3)}, {})  # (seed, speed) named, 1-D given
    assert f.finished() == set()


# ------------------------------------------------------------------ sweep.h5
def fake_members(spec, imp, members, speeds, params, **kw):
    b = len(members)
    z = np.zeros(b)
    return ImpactResult(
        df=z + 0.5,
        fpf=z + 0.25,
        size_fraction=np.full((b, 4), 0.25),
        n_clusters=np.ones(b, int),
        settled=np.ones(b, bool),
        t_settled=z + 2e-5,
        t_end=z + 3e-5,
        steps=np.full(b, 100),
        seed=np.arange(b),
        speed=np.asarray(speeds),
    )


def test_sweep_results_describe_every_dataset(tmp_path, monkeypatch):
    """The built-in `jaxdpi sweep` (4 Hamaker constants x 2 speeds x 2 seeds) through
    :func:`jaxdpi.sweep.run`, formation and impacts replaced by stand-ins."""
    from jaxdpi import sweep
    from jaxdpi.cli import config
    from jaxdpi.cli.sweep import resolve_config, schema
    from jaxdpi.io.sweep_results import SweepFile, read_sweep
    from jaxdpi.scenarios import agglomerate, impact

    cfg = resolve_config(None)  # before the stand-ins: the schema reads formation's defaults
    text = config.to_toml(cfg, schema(), comments=False)
    monkeypatch.setattr(agglomerate, "form_agglomerates", fake_form)
    monkeypatch.setattr(impact, "run_impact_members", fake_members)
    plan = sweep.plan(cfg)
    path = tmp_path / "sweep.h5"
    store = SweepFile(path, text, "microscale", plan.points, plan.swept)
    sweep.run(cfg, store, progress=False, log=lambda *a: None)
    found = assert_described(path)
    p = "points/p00000/"
    assert found[p + "df"][1:] == ("1", [])
    assert found[p + "size_fraction"] == ((4,), "1", ["cluster_size"])
    assert found[p + "t_end"][1:] == ("s", [])
    assert found[p + "dt"][1:] == ("s", [])
    assert found[p + "cohesive_acceleration"][1:] == ("m/s^2", [])
    assert found["axes/hamaker"] == ((4,), "J", ["hamaker"])
    assert found["axes/speed"] == ((2,), "m/s", ["speed"])
    assert found["axes/seed"] == ((2,), "1", ["seed"])
    with h5py.File(path) as f:
        assert_provenance(f.attrs)
        assert tomllib.loads(f.attrs["config_toml"])["grid"]["seed"] == [0, 1]
        units = json.loads(f["points"].attrs["attr_units"])
        assert units["hamaker"] == "J" and units["speed"] == "m/s" and units["seed"] == "1"
        assert f[p].attrs["hamaker"] == 1e-20 and f[p + "df"].attrs["meaning"]
    data = read_sweep(path)  # the reader works as before
    assert len(data["points"]) == 16 and data["results"][0]["size_fraction"].shape == (4,)


def test_sweep_result_without_units_is_refused(tmp_path):
    from jaxdpi.io.sweep_results import SweepFile

    f = SweepFile(tmp_path / "sweep.h5", "a = 1\n", "toy", [{"hamaker": 1e-19}])
    with pytest.raises(ValueError, match="'dff' has no units"):
        f.write_points(["p00000"], [{"hamaker": 1e-19}], [{"df": 0.5, "dff": 0.5}])
    with pytest.raises(ValueError, match="axes"):  # (cluster_size,) named, a scalar given
        f.write_points(["p00000"], [{"hamaker": 1e-19}], [{"size_fraction": 0.5}])
    assert f.finished() == set()


# ------------------------------------------------------------------ gas snapshots
def test_gas_snapshot_order_units_axes_and_settings(tmp_path):
    nx, ny, nz = 4, 3, 2
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    code = 100.0 * i + 10.0 * j + k  # (nx, ny, nz): value names its cell
    vel = np.stack([code, code + 0.1, code + 0.2], axis=-1)
    path = tmp_path / "gas_0000.h5"
    hdf5_fields.write_snapshot(
        path,
        {"velocity": vel, "pressure": code, "nu_t": code, "eps": code},
        time=1.5e-3,
        spacing=1e-3,
        origin=(0.0, -1e-3, 2e-3),
        shape=(nx, ny, nz),
        config_toml='[gas]\nspacing = 0.001\nmodel = "dynamic"\n',
    )
    found = assert_described(path)
    assert found["velocity"] == ((nz, ny, nx, 3), "m/s", ["z", "y", "x", "xyz"])
    assert found["pressure"] == ((nz, ny, nx), "Pa", ["z", "y", "x"])
    assert found["nu_t"][1] == "m^2/s" and found["eps"][1] == "1"
    with h5py.File(path) as f:
        assert_provenance(f.attrs)
        shape = tuple(f.attrs["shape"])
        assert shape == (nx, ny, nz) and f.attrs["shape_axes"] == "x,y,z"
        assert f["pressure"].shape == shape[::-1]  # stored z, y, x: the reverse of shape
        assert f["pressure"][1, 2, 3] == 100 * 3 + 10 * 2 + 1  # [z, y, x] is cell (3, 2, 1)
        assert f["velocity"][1, 2, 3, 2] == pytest.approx(321.2)  # component u_z
        assert json.loads(f.attrs["attr_units"])["spacing"] == "m"
        assert tomllib.loads(f.attrs["config_toml"])["gas"]["spacing"] == 1e-3
    back = hdf5_fields.read_snapshot(path)
    np.testing.assert_array_equal(back["velocity"], vel)
    np.testing.assert_array_equal(back["pressure"], code)
    # the XDMF sidecar lists the dimensions in the stored order too (cells + 1 for points)
    xdmf_fields.write_xdmf(
        tmp_path / "gas.xdmf",
        [(1.5e-3, path.name)],
        shape=(nx, ny, nz),
        spacing=1e-3,
        origin=(0.0, -1e-3, 2e-3),
        fields={"velocity": 3, "pressure": 1},
    )
    root = ET.parse(tmp_path / "gas.xdmf").getroot()
    assert root.find(".//Topology").get("Dimensions") == f"{nz + 1} {ny + 1} {nx + 1}"
    dims = {
        d.text.split(":/")[1]: d.get("Dimensions")
        for d in root.iter("DataItem")
        if d.text and ":/" in d.text
    }
    assert dims == {"velocity": f"{nz} {ny} {nx} 3", "pressure": f"{nz} {ny} {nx}"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gas.xdmf", "gas_0000.h5"]


def test_gas_field_without_units_or_on_another_grid_is_refused(tmp_path):
    kw = dict(time=0.0, spacing=1.0, origin=(0, 0, 0), shape=(2, 2, 2))
    with pytest.raises(ValueError, match="'vorticity' has no units"):
        hdf5_fields.write_snapshot(tmp_path / "a.h5", {"vorticity": np.zeros((2, 2, 2))}, **kw)
    with pytest.raises(ValueError, match="shape"):
        hdf5_fields.write_snapshot(tmp_path / "a.h5", {"pressure": np.zeros((2, 2, 3))}, **kw)
    hdf5_fields.write_snapshot(
        tmp_path / "a.h5", {"vorticity": np.zeros((2, 2, 2, 3))}, units={"vorticity": "1/s"}, **kw
    )
    assert datasets(tmp_path / "a.h5")["vorticity"][1] == "1/s"


# ------------------------------------------------------------------ inhaler.h5, helper
def test_inhaler_results_describe_every_dataset(tmp_path):
    n = 3
    z = np.zeros(n)
    inhaler_results.write_results(
        tmp_path / "inhaler.h5",
        attrs={"config_toml": "", "finished": True},
        particles={
            "pid": np.arange(n),
            "species": np.array([0, 1, 1]),
            "radius": z + 1e-6,
            "primaries": z + 1,
            "agglomerate": z,
        },
        exits={
            "exit_time": z,
            "exit_position": np.zeros((n, 3)),
            "exit_detached": z > 0,
            "exit_fine": z > 0,
            "exit_members": z.astype(int),
            "detach_time": z,
            "detach_x": z,
        },
        series={
            "time": np.array([0.0, 1e-3]),
            "df_exit": np.array([0.0, 0.1]),
            "carriers_inside": np.array([1.0, 0.9]),
        },
        frames={"x": np.zeros((2, n, 3)), "time": np.array([0.0, 1e-3])},
        summary={"df_exit": 0.1},
    )
    found = assert_described(tmp_path / "inhaler.h5")
    assert found["exits/exit_position"][1:] == ("m", ["particle", "xyz"])
    assert found["timeseries/df_exit"][1] == "1" and found["particles/pid"][1] == "1"
    with h5py.File(tmp_path / "inhaler.h5") as f:
        assert f["timeseries/carriers_inside"].attrs["meaning"] == "fraction of carrier primaries"


def test_dataset_helper_checks_rank(tmp_path):
    with h5py.File(tmp_path / "a.h5", "w") as f:
        d = dataset(f, "x", np.zeros((2, 3)), "m", "frame, xyz")
        assert d.attrs["axes"] == "frame,xyz"
        dataset(f, "s", 1.0, "s", "")
        with pytest.raises(ValueError, match="2 dimensions"):
            dataset(f, "y", np.zeros(4), "m", ("frame", "xyz"))


# ------------------------------------------------------------------ atomic binary files
def test_atomic_write_file_keeps_suffix_and_old_file_on_failure(tmp_path):
    path = tmp_path / "pile.npz"
    atomic_write_file(path, lambda tmp: np.savez(tmp, x=np.arange(3)))
    np.testing.assert_array_equal(np.load(path)["x"], np.arange(3))
    assert [p.name for p in tmp_path.iterdir()] == ["pile.npz"]  # no "pile.npz.npz" beside

    def dies(tmp):
        np.savez(tmp, x=np.arange(5))
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write_file(path, dies)
    np.testing.assert_array_equal(np.load(path)["x"], np.arange(3))
    assert [p.name for p in tmp_path.iterdir()] == ["pile.npz"]
    assert oct(path.stat().st_mode & 0o777) == "0o644"


def test_figure_written_atomically_as_png(tmp_path):
    from jaxdpi.plot._mpl import use_file_backend

    use_file_backend()
    import matplotlib.pyplot as plt

    from jaxdpi.plot.inhaler import _save

    fig, ax = plt.subplots()
    ax.plot([0, 1])
    _save(fig, str(tmp_path / "f.png"))
    plt.close(fig)
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
