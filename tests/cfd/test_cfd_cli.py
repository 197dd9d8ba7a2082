"""``jaxdpi gas``: progress, HDF5 snapshots + XDMF, figure, atomic writes."""

import json
import tomllib
import xml.etree.ElementTree as ET

import numpy as np

from jaxdpi.cli import main
from jaxdpi.io import hdf5_fields
from jaxdpi.io.checkpoint import read_header


def _run(argv):
    return main(["gas", *argv])


def test_gas_command_writes_snapshots_xdmf_and_figure(tmp_path, capsys):
    out = tmp_path / "run"
    rc = _run(
        [
            "--spacing",
            "0.875e-3",
            "--time",
            "2e-4",
            "--start-time",
            "0.2",
            "--snapshots",
            "2",
            "--model",
            "smagorinsky",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    log = capsys.readouterr().out
    assert "chunk 1/2" in log and "chunk 2/2" in log
    files = sorted(p.name for p in out.iterdir())
    assert files[0].startswith("checkpoint.") and files[0].endswith(".eqx")
    assert files[1:] == [
        "checkpoint.json",
        "gas.xdmf",
        "gas_0000.h5",
        "gas_0001.h5",
        "midplane_speed.png",
        "summary.json",
    ]  # no temporary files left behind
    snap = hdf5_fields.read_snapshot(out / "gas_0001.h5")
    shape = tuple(int(n) for n in snap["attrs"]["shape"])
    assert snap["velocity"].shape == (*shape, 3)
    for name in ("pressure", "nu_t", "eps"):
        assert snap[name].shape == shape
    assert np.all(np.isfinite(snap["velocity"])) and np.abs(snap["velocity"]).max() > 1.0
    assert snap["nu_t"].max() > 0
    run = tomllib.loads(snap["attrs"]["config_toml"])["gas"]  # the run's settings, resolved
    assert run["spacing"] == 0.875e-3 and run["model"] == "smagorinsky" and run["dt"] > 0
    grids = ET.parse(out / "gas.xdmf").getroot().findall(".//Grid[@GridType='Uniform']")
    assert len(grids) == 2
    items = [d.text for d in grids[1].iter("DataItem") if d.get("Format") == "HDF"]
    assert "gas_0001.h5:/velocity" in items
    summary = json.loads((out / "summary.json").read_text())
    assert summary["q_in"] > 0 and summary["dp"] > 0


def test_gas_command_reports_bad_input(tmp_path, capsys):
    rc = _run(["--spacing", "2e-3", "--out", str(tmp_path / "x")])
    assert rc == 2
    assert "spacing" in capsys.readouterr().err
    rc = _run(["--flow-lpm", "-5", "--out", str(tmp_path / "y")])
    assert rc == 2
    assert "flow_lpm" in capsys.readouterr().err


RESUME_ARGS = [
    "--spacing",
    "0.875e-3",
    "--time",
    "3e-4",
    "--start-time",
    "0.2",
    "--snapshots",
    "3",
    "--model",
    "dynamic",
]


def test_interrupted_gas_run_resumes_to_the_uninterrupted_result(tmp_path, monkeypatch, capsys):
    """Kill a 3-chunk run while it writes its third snapshot, resume it: same state, bit for bit."""
    assert _run([*RESUME_ARGS, "--out", str(tmp_path / "whole")]) == 0

    calls = {"n": 0}
    real_write = hdf5_fields.write_snapshot

    def dies_on_third_snapshot(*a, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt("simulated interruption")
        return real_write(*a, **k)

    monkeypatch.setattr(hdf5_fields, "write_snapshot", dies_on_third_snapshot)
    assert _run([*RESUME_ARGS, "--out", str(tmp_path / "cut")]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (
        "jaxdpi gas: interrupted after 2/3 chunks, last checkpoint after chunk 2/3; "
        "run the same command with --resume to continue"
    )
    monkeypatch.setattr(hdf5_fields, "write_snapshot", real_write)
    progress = read_header(tmp_path / "cut" / "checkpoint.json", kind="gas")["progress"]
    assert progress["chunks_done"] == 2 and len(progress["snapshots"]) == 2
    capsys.readouterr()

    assert _run([*RESUME_ARGS, "--out", str(tmp_path / "cut"), "--resume"]) == 0
    log = capsys.readouterr().out
    assert "resuming from checkpoint.json: chunk 2/3 done" in log
    assert "chunk 3/3" in log and "chunk 1/3" not in log
    # the same bytes in every leaf of the solver state: bit for bit the same run
    whole = read_header(tmp_path / "whole" / "checkpoint.json")["leaves"]
    resumed = read_header(tmp_path / "cut" / "checkpoint.json")["leaves"]
    assert resumed["signature"] == whole["signature"]
    assert resumed["sha256"] == whole["sha256"]
    a = hdf5_fields.read_snapshot(tmp_path / "whole" / "gas_0002.h5")
    b = hdf5_fields.read_snapshot(tmp_path / "cut" / "gas_0002.h5")
    np.testing.assert_array_equal(a["velocity"], b["velocity"])
    grids = (
        ET.parse(tmp_path / "cut" / "gas.xdmf").getroot().findall(".//Grid[@GridType='Uniform']")
    )
    assert len(grids) == 3


def test_gas_run_refuses_to_overwrite_or_to_resume_with_other_settings(tmp_path, capsys):
    out = str(tmp_path / "run")
    args = [*RESUME_ARGS[:-2], "--model", "smagorinsky", "--snapshots", "1", "--out", out]
    assert _run(args) == 0
    capsys.readouterr()
    assert _run(args) == 2  # a finished run is not overwritten
    assert "--resume" in capsys.readouterr().err
    longer = [a if a != "3e-4" else "6e-4" for a in args]
    assert _run([*longer, "--resume"]) == 2
    err = capsys.readouterr().err
    assert "--time=0.0006" in err and "run: 0.0003" in err
    assert (
        _run([*args, "--resume"]) == 0
    )  # the same settings: nothing left to do, summary rewritten


def test_gas_run_refuses_a_pickle_checkpoint(tmp_path, capsys):
    out = tmp_path / "old"
    out.mkdir()
    (out / "checkpoint.pkl").write_bytes(b"\x80\x04K\x01.")
    args = [*RESUME_ARGS[:-2], "--model", "smagorinsky", "--snapshots", "1", "--out", str(out)]
    assert _run([*args, "--resume"]) == 2
    assert "pickle checkpoint" in capsys.readouterr().err
