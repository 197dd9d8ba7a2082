"""`jaxdpi sweep` resumes inside a group: Ctrl-C between two stopping-rule checks of the
running group, then the same command continues from the group's last checkpoint, bit
for bit, and removes the checkpoint once the group is in sweep.h5.

The pattern of test_microscale_resume.py: Ctrl-C is a progress bar whose ``update``
(called by the runner after each chunk's checkpoint) raises ``KeyboardInterrupt``, which
leaves on disk what a kill after that checkpoint leaves (checkpoints are written
atomically, test_checkpoint.py); the agglomerates are unformed (API at their insertion
places) to keep the test quick. One group of two points (N = 13: 10 API, two impact
speeds), 8 checks at most.
"""

import functools
import shutil

import numpy as np
import pytest
from interrupts import interrupting

from jaxdpi.cli import main
from jaxdpi.io.sweep_results import read_sweep
from jaxdpi.scenarios import _impact_run
from jaxdpi.scenarios import agglomerate as ag

# The batch of test_microscale_resume.py (layout, run control, two speeds): in one
# pytest process the two tests share the compiled programs.
SWEEP = """
[sweep]
factor = 13
[grid]
hamaker = [{a}]
speed = [0.3, 1.0]
[impact]
min_after_contact = 5e-6
max_time = 40e-6
check_every = 5e-6
settle_checks = 2
"""
GROUP = "checkpoints/group_001.json"


@functools.wraps(ag.form_agglomerates)  # its signature: the CLI schema reads its defaults
def unformed(spec, seeds, *args, **kwargs):
    """Stand-in for formation: API at their random insertion places, one set per seed."""
    rng = [np.random.default_rng(int(s)) for s in seeds]
    x = [
        ag.insert_api(r, spec.n_sim, spec.carrier_radius, spec.sim_api_radius, (2e-9, 20e-9))
        for r in rng
    ]
    return ag.Formed(api_positions=np.stack(x), **{f: None for f in ag.Formed._fields[1:]})


def sweep_argv(folder, out, a=1e-19):
    cfg = folder / f"s_{a:g}.toml"
    cfg.write_text(SWEEP.format(a=a))
    return ["sweep", "--config", str(cfg), "--out", str(out), "--no-progress", "--no-plot"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted sweep's sweep.h5."""
    folder = tmp_path_factory.mktemp("ref")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ag, "form_agglomerates", unformed)
        assert main(sweep_argv(folder, folder / "out")) == 0
    return read_sweep(folder / "out" / "sweep.h5")


def assert_same(data, ref):
    assert data["names"] == ref["names"] and data["points"] == ref["points"]
    for r, q in zip(data["results"], ref["results"], strict=True):
        assert set(r) == set(q)
        for name in r:
            if name != "wall_time_s":  # the one field that is not a result of the physics
                np.testing.assert_array_equal(r[name], q[name], err_msg=name)


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory, reference):
    """The same sweep stopped by Ctrl-C after the group's second check: (folder, out, rc,
    last stderr line)."""
    import contextlib
    import io

    folder = tmp_path_factory.mktemp("cut")
    err = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stderr(err):
        mp.setattr(ag, "form_agglomerates", unformed)
        mp.setattr(_impact_run, "Progress", interrupting(2))  # where the loop looks it up
        rc = main(sweep_argv(folder, folder / "out"))
    return folder, folder / "out", rc, err.getvalue().strip().splitlines()[-1]


def test_ctrl_c_inside_a_group_exits_130_and_the_same_command_resumes_bit_identical(
    interrupted, reference, monkeypatch, capsys, tmp_path
):
    folder, cut, rc, last = interrupted
    assert rc == 130
    assert last == (
        "jaxdpi sweep: group 1/1: interrupted after 2/8 chunks, last checkpoint after chunk "
        "2/8; 0 finished points are saved; run the same command to continue"
    )
    assert (cut / GROUP).exists() and read_sweep(cut / "sweep.h5")["names"] == []
    out = tmp_path / "out"
    shutil.copytree(cut, out)  # the other test reuses the interrupted folder
    monkeypatch.setattr(ag, "form_agglomerates", unformed)
    assert main(sweep_argv(folder, out)) == 0
    assert f"[group 1/1] resuming inside the group from {out / GROUP}" in capsys.readouterr().err
    assert not (out / "checkpoints").exists()  # removed once the group is stored
    data = read_sweep(out / "sweep.h5")
    assert_same(data, reference)
    assert all(r["wall_time_s"] > 0 for r in data["results"])


def test_a_changed_sweep_refuses_the_stale_checkpoint(interrupted, monkeypatch, capsys, tmp_path):
    folder, cut, _, _ = interrupted
    monkeypatch.setattr(ag, "form_agglomerates", unformed)
    out = tmp_path / "out"
    shutil.copytree(cut, out)
    # another Hamaker constant: the results file refuses the folder before anything runs
    assert main(sweep_argv(folder, out, a=2e-19)) == 2
    assert "sweep.h5 holds results of a different sweep configuration" in capsys.readouterr().err
    # without the results file, the group's checkpoint header refuses it
    (out / "sweep.h5").unlink()
    assert main(sweep_argv(folder, out, a=2e-19)) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"jaxdpi sweep: error: checkpoint {out / GROUP} belongs to another")
    assert "start_digest" in err and (out / GROUP).exists()  # refused, not overwritten
