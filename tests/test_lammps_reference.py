"""jaxdpi.io.lammps_reference: log parsing always; a short real run only where lmp exists."""

import pytest

from jaxdpi.io import lammps_reference as L

LOG = """\
LAMMPS (29 Sep 2021 - Update 2)
units           si
run             ${nsteps}
Step Atoms c_ke c_cnavg CPU
       0    13100 3.5739543e-09    1.9847328            0
    2000    13100 3.5739389e-09    1.9847328    5.0231995
Loop time of 5.02324 on 1 procs for 2000 steps with 13100 atoms

100.0% CPU use with 1 MPI tasks x 1 OpenMP threads

MPI task timing breakdown:
Section |  min time  |  avg time  |  max time  |%varavg| %total
---------------------------------------------------------------
Pair    | 4.0149     | 4.0149     | 4.0149     |   0.0 | 79.93
Neigh   | 0.10562    | 0.10562    | 0.10562    |   0.0 |  2.10
Comm    | 0.0011     | 0.0011     | 0.0011     |   0.0 |  0.02
Output  | 0.0401     | 0.0401     | 0.0401     |   0.0 |  0.80
Modify  | 0.7503     | 0.7503     | 0.7503     |   0.0 | 14.94
Other   |            | 0.1112     |            |       |  2.21

Total # of neighbors = 13771
Ave neighs/atom = 1.0512214
Neighbor list builds = 6
Dangerous builds = 0
Total wall time: 0:00:05
"""


def test_parse_log():
    r = L.parse_log(LOG)
    assert r["loop_time_s"] == pytest.approx(5.02324)
    assert (r["procs"], r["steps"], r["atoms"]) == (1, 2000, 13100)
    assert r["particle_steps_per_s"] == pytest.approx(13100 * 2000 / 5.02324)
    assert r["lammps_version"] == "29 Sep 2021 - Update 2"
    assert r["breakdown"]["Pair"] == pytest.approx(79.93)
    assert r["breakdown"]["Other"] == pytest.approx(2.21)
    assert r["breakdown_s"]["Modify"] == pytest.approx(0.7503)
    assert r["breakdown_s"]["Other"] == pytest.approx(0.1112)
    assert r["neighbor_list_builds"] == 6 and r["dangerous_builds"] == 0
    assert r["total_neighbors"] == 13771
    assert r["ave_neighs_per_atom"] == pytest.approx(1.0512214)
    assert (r["mpi_tasks"], r["omp_threads"]) == (1, 1)


def test_parse_log_without_loop_line():
    with pytest.raises(L.LammpsError, match="Loop time"):
        L.parse_log("LAMMPS (29 Sep 2021)\nERROR: something\n")


def test_bad_arguments():
    with pytest.raises(ValueError, match="workload"):
        L.run_lammps("c", 10)
    with pytest.raises(ValueError, match="model"):
        L.run_lammps("b", 10, model="full")


def _anchors_present():
    try:
        L.find_anchor_dir()
    except FileNotFoundError:
        return False
    return True


@pytest.mark.skipif(
    not (L.lammps_available() and _anchors_present()),
    reason="LAMMPS (lmp with GRANULAR) or the shared anchors not available",
)
def test_short_real_run():
    r = L.run_lammps("b", nsteps=20, model="jkr", core=None, repeats=1)
    assert r["atoms"] == 13100 and r["steps"] == 20
    assert r["particle_steps_per_s_median"] > 0 and len(r["all"]) == 1
    assert r["lammps_version"].startswith("29 Sep 2021")
