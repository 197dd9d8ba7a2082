"""HDF5 results: schema, atomic writes, resume bookkeeping and the XDMF sidecar."""

import os
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from jaxdpi.dem import DEMParams
from jaxdpi.io import hdf5_results as hr
from jaxdpi.io.xdmf_particles import write_xdmf


def point_data(rng, s=2, v=3):
    return {
        "seed": np.arange(s),
        "speed": np.linspace(0.2, 1, v),
        "df": rng.uniform(size=(s, v)),
        "fpf": rng.uniform(size=(s, v)),
    }


def test_round_trip_and_resume_list(tmp_path):
    rng = np.random.default_rng(0)
    f = hr.ResultsFile(tmp_path / "r.h5", "[sweep]\nseeds = 2\n", DEMParams.create())
    assert f.finished() == set()
    d = point_data(rng)
    f.write_point("wall_90_N1_representative", d, {"factor": 1, "test": "wall_90"})
    again = hr.ResultsFile(tmp_path / "r.h5", "[sweep]\nseeds = 2\n")
    assert again.finished() == {"wall_90_N1_representative"}
    out = hr.read_results(tmp_path / "r.h5")
    np.testing.assert_array_equal(out["wall_90_N1_representative"]["df"], d["df"])
    assert out["wall_90_N1_representative"]["attrs"]["factor"] == 1
    with h5py.File(tmp_path / "r.h5") as h:
        assert h.attrs["schema"] == hr.SCHEMA
        assert float(h["params/hamaker"][()]) == pytest.approx(1e-19)


def test_failed_write_leaves_old_file_and_no_temporaries(tmp_path):
    rng = np.random.default_rng(1)
    f = hr.ResultsFile(tmp_path / "r.h5", "a = 1\n")
    f.write_point("p1", point_data(rng), {})
    before = (tmp_path / "r.h5").read_bytes()
    with pytest.raises(TypeError):
        f.write_point("p2", {"df": object()}, {})  # h5py cannot store it
    assert (tmp_path / "r.h5").read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["r.h5"]
    assert f.finished() == {"p1"}


def test_other_configuration_refused(tmp_path):
    hr.ResultsFile(tmp_path / "r.h5", "a = 1\n")
    with pytest.raises(ValueError, match="different configuration"):
        hr.ResultsFile(tmp_path / "r.h5", "a = 2\n")


def test_unwritable_folder_named(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ValueError, match="output folder"):
        hr.check_writable(blocker / "sub")


def test_xdmf_sidecar_points_at_existing_datasets(tmp_path):
    h5 = tmp_path / "r.h5"
    with h5py.File(h5, "w") as f:
        g = f.create_group("points/p/frames")
        g["x"] = np.zeros((2, 5, 3))
        g["radius"] = np.ones(5)
        g["species"] = np.zeros(5, np.int32)
    path = write_xdmf(tmp_path / "p.xdmf", h5, "/points/p/frames", 2, 5)
    root = ET.parse(path).getroot()
    grids = root.findall(".//Grid[@GridType='Uniform']")
    assert len(grids) == 2
    with h5py.File(h5) as f:
        for item in root.iter("DataItem"):
            if item.get("Format") == "HDF":
                name, ds = item.text.split(":")
                assert name == "r.h5" and ds in f
