from pathlib import Path

import numpy as np
import pytest

from jaxdpi.io.lammps_data import read_lammps_data

TINY = """\
tiny test file

3 atoms
2 atom types

0 1.0e-3 xlo xhi
-1e-4 2e-4 ylo yhi
0.0 4.5e-4 zlo zhi

Atoms # sphere

3 2 5e-06 1520.0 3.0e-5 2.0e-5 1.0e-5
1 1 7e-05 1520.0 1.0e-4 1.1e-4 1.2e-4 0 0 1
2 2 5e-06 1400 2.0e-4 2.1e-4 2.2e-4

Velocities

2 0.1 0.2 0.3 4 5 6
3 -0.5 0 0.5 0 0 0
1 1e-3 0 0 0 0 -7
"""

SHARED_B = Path("../shared/anchors/lammps/b_agglom.data")


def _write(tmp_path, text, name="t.data"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_tiny_file_parse(tmp_path):
    d = read_lammps_data(_write(tmp_path, TINY))
    np.testing.assert_array_equal(d["ids"], [1, 2, 3])
    np.testing.assert_array_equal(d["types"], [1, 2, 2])
    np.testing.assert_allclose(d["diameter"], [7e-5, 5e-6, 5e-6])
    np.testing.assert_allclose(d["density"], [1520.0, 1400.0, 1520.0])
    np.testing.assert_allclose(
        d["positions"],
        [[1.0e-4, 1.1e-4, 1.2e-4], [2.0e-4, 2.1e-4, 2.2e-4], [3.0e-5, 2.0e-5, 1.0e-5]],
    )
    np.testing.assert_allclose(d["velocities"], [[1e-3, 0, 0], [0.1, 0.2, 0.3], [-0.5, 0, 0.5]])
    np.testing.assert_allclose(d["angular_velocities"], [[0, 0, -7], [4, 5, 6], [0, 0, 0]])
    assert d["has_velocities"]
    np.testing.assert_array_equal(d["image"], [[0, 0, 1], [0, 0, 0], [0, 0, 0]])
    np.testing.assert_allclose(d["box"], [[0, 1e-3], [-1e-4, 2e-4], [0, 4.5e-4]])
    assert d["box"].shape == (3, 2)
    assert d["positions"].shape == (3, 3) and d["positions"].dtype == np.float64
    assert d["n_atom_types"] == 2 and d["tilt"] is None


def test_no_velocities_gives_zeros(tmp_path):
    text = TINY.split("Velocities")[0]
    d = read_lammps_data(_write(tmp_path, text))
    assert not d["has_velocities"]
    assert d["angular_velocities"] is None
    np.testing.assert_array_equal(d["velocities"], np.zeros((3, 3)))


@pytest.mark.parametrize(
    "old, new, match",
    [
        (
            "1 1 7e-05 1520.0 1.0e-4 1.1e-4 1.2e-4 0 0 1",
            "1 1 7e-05 1520.0 1.0e-4 1.1e-4",
            r":13: Atoms line has 6 columns",
        ),
        ("2 2 5e-06 1400 2.0e-4", "2 2 5e-06 abc 2.0e-4", r":14: cannot parse Atoms line"),
        ("3 atoms", "4 atoms", r"Atoms section has 3 lines but the header says 4"),
        ("3 -0.5 0 0.5 0 0 0", "3 -0.5 0 0.5 0 0", r":19: Velocities line has 6 columns"),
        ("3 -0.5 0 0.5 0 0 0", "9 -0.5 0 0.5 0 0 0", r":19: .*unknown atom id 9"),
        ("2 2 5e-06 1400", "3 2 5e-06 1400", r":14: duplicate atom id 3"),
        ("Atoms # sphere", "Atoms # atomic", r":10: atom style hint"),
        ("0 1.0e-3 xlo xhi", "0 1.0e-3 xlo", r":6: unrecognised header line"),
        ("Velocities", "Bonds", r":16: unsupported section"),
        ("3 2 5e-06 1520.0", "3 5 5e-06 1520.0", r":12: atom type 5 outside 1..2"),
    ],
)
def test_malformed_raises_with_line(tmp_path, old, new, match):
    assert old in TINY
    with pytest.raises(ValueError, match=match):
        read_lammps_data(_write(tmp_path, TINY.replace(old, new, 1)))


def test_missing_box_line(tmp_path):
    with pytest.raises(ValueError, match="zlo zhi"):
        read_lammps_data(_write(tmp_path, TINY.replace("0.0 4.5e-4 zlo zhi\n", "")))


@pytest.mark.skipif(not SHARED_B.exists(), reason="shared LAMMPS anchor b_agglom.data not present")
def test_shared_b_agglom():
    d = read_lammps_data(SHARED_B)
    assert d["ids"].shape == (13100,)
    np.testing.assert_array_equal(d["ids"], np.arange(1, 13101))
    carriers = d["types"] == 1
    assert carriers.sum() == 100
    np.testing.assert_allclose(d["diameter"][carriers], 7e-5)
    np.testing.assert_allclose(d["diameter"][~carriers], 5e-6)
    np.testing.assert_allclose(d["density"], 1520.0)
    np.testing.assert_allclose(d["box"], [[0, 5e-4], [0, 5e-4], [0, 4.5e-4]])
    speed = np.linalg.norm(d["velocities"], axis=1)
    np.testing.assert_allclose(speed, 0.5, rtol=1e-5)
    assert (d["positions"] >= d["box"][:, 0]).all() and (d["positions"] <= d["box"][:, 1]).all()
