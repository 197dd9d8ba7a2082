"""``jaxdpi gas``: progress, HDF5 snapshots + XDMF, figure, atomic writes."""

import json
import xml.etree.ElementTree as ET

import numpy as np

from jaxdpi.cfd import cli as gas_cli
from jaxdpi.io import hdf5_fields


def _run(argv):
    import argparse

    parser = argparse.ArgumentParser()
    gas_cli.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["gas", *argv])
    return args.func(args)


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
    assert files == [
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
    assert "peak_flow_lpm" in capsys.readouterr().err
