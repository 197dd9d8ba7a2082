"""A microscale point resumes inside its impacts: Ctrl-C between two stopping-rule checks,
then the same call (or command) continues from the last check, bit for bit.

Ctrl-C is simulated by a progress bar whose ``update`` (called by the runner after each
chunk's checkpoint) raises ``KeyboardInterrupt``. The agglomerates are unformed (API at
their random insertion places): formation is not what is tested, and skipping it keeps
the tests quick. Tiny layout (N = 13: 10 API), 2 members, a few checks.
"""

import types

import h5py
import numpy as np
import pytest
from interrupts import interrupting

from jaxdpi.cli import main
from jaxdpi.dem import DEMParams
from jaxdpi.runner import Interrupted, Progress
from jaxdpi.scenarios import _impact_run as impact_run
from jaxdpi.scenarios import agglomerate as ag
from jaxdpi.scenarios import impact as im
from jaxdpi.scenarios import microscale as ms

SPEC = ag.AgglomerateSpec(factor=13)
RUN = dict(check_every=5e-6, min_after_contact=5e-6, settle_checks=2, max_time=40e-6)
SPEEDS = [0.3, 1.0]
PARAMS = DEMParams.create(hamaker=1e-19)  # the sweep's default [params]
POINT = "wall_90_N13_representative"
FIELDS = ("df", "fpf", "size_fraction", "n_clusters", "settled", "t_settled", "t_end", "steps")


def unformed(seeds):
    """(S, n_sim, 3) API positions at their random insertion places, one set per seed."""
    return np.stack(
        [
            ag.insert_api(
                np.random.default_rng(int(s)),
                SPEC.n_sim,
                SPEC.carrier_radius,
                SPEC.sim_api_radius,
                (2e-9, 20e-9),
            )
            for s in seeds
        ]
    )


def impacts(**kw):
    return im.run_impacts(
        SPEC, im.ImpactSpec(**RUN), unformed([0]), SPEEDS, PARAMS, keep_positions=True, **kw
    )


@pytest.fixture(scope="module")
def reference():
    """The uninterrupted run (no checkpoint) and its number of checks."""
    r = impacts()
    checks = int(r.steps.max()) // int(round(RUN["check_every"] / im.ImpactSpec().dt))
    assert 3 <= checks  # enough checks to interrupt in the middle
    return r, checks


def assert_same(r, ref):
    for name in FIELDS + ("final_x", "final_v"):
        np.testing.assert_array_equal(getattr(r, name), getattr(ref, name), err_msg=name)


@pytest.mark.parametrize("where", ["middle", "end"])
def test_interrupted_impacts_resume_bit_identical(tmp_path, monkeypatch, reference, where):
    ref, checks = reference
    after = 2 if where == "middle" else checks  # "end": stopped after the last checkpoint
    path = tmp_path / "ck" / "point.json"
    monkeypatch.setattr(impact_run, "Progress", interrupting(after))
    with pytest.raises(Interrupted) as exc:
        impacts(checkpoint=path)
    assert exc.value.checkpointed == after and path.exists()
    monkeypatch.setattr(impact_run, "Progress", Progress)
    assert_same(impacts(checkpoint=path), ref)


def test_checkpoint_of_another_batch_is_refused(tmp_path, monkeypatch, reference):
    path = tmp_path / "point.json"
    monkeypatch.setattr(impact_run, "Progress", interrupting(1))
    with pytest.raises(Interrupted):
        impacts(checkpoint=path)
    monkeypatch.setattr(impact_run, "Progress", Progress)
    with pytest.raises(ValueError, match="another impact batch.*speeds"):
        im.run_impacts(
            SPEC, im.ImpactSpec(**RUN), unformed([0]), SPEEDS[::-1], PARAMS, checkpoint=path
        )


TINY = f"""
[sweep]
tests = ["wall_90"]
factors = [13]
speeds = {SPEEDS}
seeds = 1
[impact]
check_every = {RUN["check_every"]}
min_after_contact = {RUN["min_after_contact"]}
settle_checks = {RUN["settle_checks"]}
max_time = {RUN["max_time"]}
[output]
frames = true
"""


def test_ctrl_c_in_a_point_exits_130_and_the_same_command_resumes(
    tmp_path, monkeypatch, capsys, reference
):
    ref, _ = reference
    monkeypatch.setattr(
        ms,
        "form_agglomerates",
        lambda spec, seeds, *a, **k: types.SimpleNamespace(api_positions=unformed(seeds)),
    )
    (tmp_path / "c.toml").write_text(TINY)
    out = tmp_path / "out"
    argv = ["microscale", "--config", str(tmp_path / "c.toml"), "--out", str(out)]
    argv += ["--no-progress", "--no-plot"]
    monkeypatch.setattr(impact_run, "Progress", interrupting(2))
    assert main(argv) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == (
        f"jaxdpi microscale: {POINT}: interrupted after 2/8 chunks, last checkpoint after "
        "chunk 2/8; run the same command to continue"
    )
    assert (out / "checkpoints" / f"{POINT}.json").exists()
    with h5py.File(out / "results.h5") as f:
        assert POINT not in f["points"]
    monkeypatch.setattr(impact_run, "Progress", Progress)
    assert main(argv) == 0
    assert f"{POINT}: resuming from" in capsys.readouterr().err
    assert not (out / "checkpoints").exists()  # removed once the point is stored
    with h5py.File(out / "results.h5") as f:
        g = f[f"points/{POINT}"]
        for name in FIELDS:
            np.testing.assert_array_equal(g[name][()][0], getattr(ref, name), err_msg=name)
        np.testing.assert_array_equal(g["frames/x"][()], ref.final_x)
        assert g.attrs["wall_time_s"] > 0
