"""``jaxdpi fit`` on the inhaler problem (``[fit] problem = "inhaler"``,
:mod:`jaxdpi.cli.fit_inhaler`): configuration checks, Brent on the seed mean, resume from
``evaluations.json``, the seed-scatter uncertainty.

A whole inhaler run takes minutes, so the runs are replaced by a stand-in at the same
interface (``InhalerProblem.run_group``): a count-like FPF that falls with ln A as a
logistic, quantised to 1/130 as a count of 130 API would be, offset per seed. The
inhaler runs themselves, and the sweep's driving of them, are tested in
tests/test_inhaler*.py and tests/test_sweep.py."""

import json
import math
import tomllib

import numpy as np
import pytest

from jaxdpi import calibrate as cal
from jaxdpi.cli import main as jaxdpi
from jaxdpi.sweep import InhalerProblem

A_MID = 3e-19  # J: where the stand-in's FPF crosses one half (seed 0)
SEED_OFFSET = 0.02  # FPF per seed number


def stand_in_fpf(hamaker: float, seed: int) -> float:
    exact = 1.0 / (1.0 + hamaker / A_MID) + SEED_OFFSET * seed
    return round(130 * exact) / 130


@pytest.fixture
def runs(monkeypatch):
    """Replace the inhaler runs by the stand-in; returns the list of runs made."""
    made = []

    def run_group(self, points, mesh=None, progress=False, label=None, names=None, checkpoint=None):
        out = []
        for p, name in zip(points, names):
            made.append(name)
            fpf = stand_in_fpf(p["hamaker"], p["seed"])
            out.append({"df": min(1.0, 1.2 * fpf), "fpf": fpf, "t_end": 0.014})
        return out

    monkeypatch.setattr(InhalerProblem, "run_group", run_group)
    return made


def _run(argv, capsys):
    rc = jaxdpi(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def _config(tmp_path, text):
    path = tmp_path / "fit.toml"
    path.write_text('[fit]\nproblem = "inhaler"\n' + text)
    return str(path)


def test_identifiability_recovers_the_hamaker_constant_and_a_rerun_runs_nothing(
    tmp_path, capsys, runs
):
    cfg = _config(tmp_path, "target_hamaker = 2e-19\nseeds = [0, 1, 2]\nbracket = [1e-20, 1e-17]\n")
    out = tmp_path / "out"
    rc, stdout, err = _run(["fit", "--config", cfg, "--out", str(out)], capsys)
    assert rc == 0, err
    res = json.loads((out / "fit.json").read_text())
    # Same seeds at every A: the seed mean at A_true is the target, and the step of the
    # quantised FPF that holds it is a few % wide in A.
    assert res["hamaker_J"] == pytest.approx(2e-19, rel=0.05)
    assert res["problem"] == "inhaler" and res["seeds"] == [0, 1, 2]
    assert len(runs) == res["runs_total"] == 3 * (res["evaluations"] + 1)  # + the target
    assert set(runs) == {f"A{h['hamaker_J']:.9e}_s{s}" for h in res["history"] for s in (0, 1, 2)}
    held = json.loads((out / "evaluations.json").read_text())
    assert sorted(held["runs"]) == sorted(runs)
    # Rerun: every run is read back, Brent replays the same sequence.
    runs.clear()
    rc, _, err = _run(["fit", "--config", cfg, "--out", str(out)], capsys)
    assert rc == 0 and runs == []
    again = json.loads((out / "fit.json").read_text())
    assert again["hamaker_J"] == res["hamaker_J"] and again["runs_this_session"] == 0
    # A new target reuses the runs it shares (the two bracket ends at least).
    cfg2 = _config(tmp_path, "target = 0.45\nseeds = [0, 1, 2]\nbracket = [1e-20, 1e-17]\n")
    rc, _, err = _run(["fit", "--config", cfg2, "--out", str(out)], capsys)
    assert rc == 0, err
    res2 = json.loads((out / "fit.json").read_text())
    mean = np.mean([stand_in_fpf(res2["hamaker_J"], s) for s in (0, 1, 2)])
    assert abs(mean - 0.45) <= 1.5 / 130  # within a count step of the target
    assert len(runs) == 3 * res2["evaluations"] - 6


def test_uncertainty_from_the_seed_scatter_through_the_local_slope():
    # exact linear model: mean = 0.5 - 0.2 (x - x0), sample std 0.03 everywhere
    x = np.array([-3.0, -1.0, 0.5, 2.0])
    means = 0.5 - 0.2 * x
    unc = cal.root_uncertainty(x, means, np.full(4, 0.03), n_seeds=4, log_a=0.0)
    assert unc["slope_per_lnA"] == pytest.approx(-0.2)
    assert unc["delta_log_a"] == pytest.approx(0.03 / (0.2 * 2))
    one = cal.root_uncertainty(x, means, np.full(4, np.nan), n_seeds=1, log_a=0.0)
    assert math.isnan(one["delta_log_a"])


def test_a_run_that_lets_nothing_out_is_a_clear_error(tmp_path, capsys, monkeypatch):
    def nothing_left(self, points, names=None, **kw):
        return [{"df": float("nan"), "fpf": float("nan"), "t_end": 1e-4} for _ in points]

    monkeypatch.setattr(InhalerProblem, "run_group", nothing_left)
    cfg = _config(tmp_path, "target = 0.3\n")
    rc, _, err = _run(["fit", "--config", cfg, "--out", str(tmp_path / "out")], capsys)
    assert rc != 0 and "no API left the device" in err and "end_time" in err


def test_config_errors_name_the_key_and_write_nothing(tmp_path, capsys, runs):
    out = tmp_path / "out"
    for text, words in [
        ("target = 0.3\ntarget_hamaker = 1e-19\n", "not both"),
        ("bracket = [1e-18, 1e-20]\n", "bracket"),
        ("seeds = []\n", "seeds"),
        ("quantity = 'fp'\n", "quantity"),
        ("target = 0.3\n[dose]\nfactor = 7\n", "factor"),
        ("target = 0.3\n[gas]\nflow = 30\n", "flow"),
    ]:
        rc, _, err = _run(["fit", "--config", _config(tmp_path, text), "--out", str(out)], capsys)
        assert rc == 2 and words in err and len(err.strip().splitlines()) == 1, (text, err)
    path = tmp_path / "bad.toml"
    path.write_text('[fit]\nproblem = "inhaller"\n')
    rc, _, err = _run(["fit", "--config", str(path), "--out", str(out)], capsys)
    assert rc == 2 and "problem" in err
    assert not out.exists() and runs == []


def test_other_run_settings_in_the_same_out_are_refused(tmp_path, capsys, runs):
    out = str(tmp_path / "out")
    cfg = _config(tmp_path, "target = 0.4\nbracket = [1e-20, 1e-17]\n")
    assert _run(["fit", "--config", cfg, "--out", out], capsys)[0] == 0
    cfg = _config(tmp_path, "target = 0.4\nbracket = [1e-20, 1e-17]\n[gas]\nflow_lpm = 30.0\n")
    rc, _, err = _run(["fit", "--config", cfg, "--out", out], capsys)
    assert rc == 2 and "another inhaler fit configuration" in err


def test_print_config_shows_the_inhaler_sections(tmp_path, capsys):
    rc, out, _ = _run(["fit", "--config", _config(tmp_path, ""), "--print-config"], capsys)
    assert rc == 0
    cfg = tomllib.loads(out)
    assert set(cfg) == {"dose", "params", "gas", "coupling", "run", "fit"}
    assert cfg["fit"]["problem"] == "inhaler" and cfg["fit"]["quantity"] == "fpf"


def test_the_paper_fit_example_is_a_valid_inhaler_fit():
    from pathlib import Path

    from jaxdpi.cli import fit

    path = Path(__file__).resolve().parents[1] / "examples" / "fit_inhaler_paper.toml"
    cfg = fit.resolve_config(path)
    assert cfg["fit"]["problem"] == "inhaler" and cfg["fit"]["target"] == 0.307
    assert cfg["dose"]["method"] == "full" and cfg["dose"]["factor"] == 1


def test_the_identifiability_example_brackets_its_true_hamaker_by_a_decade_each_side():
    from pathlib import Path

    from jaxdpi.cli import fit

    path = Path(__file__).resolve().parents[1] / "examples" / "fit_inhaler_identifiability.toml"
    cfg = fit.resolve_config(path)
    a_true = cfg["fit"]["target_hamaker"]
    lo, hi = cfg["fit"]["bracket"]
    assert cfg["fit"]["problem"] == "inhaler" and cfg["fit"].get("target") is None
    np.testing.assert_allclose([lo / a_true, hi / a_true], [0.1, 10.0])
    assert cfg["dose"]["api_per_carrier"] % cfg["dose"]["factor"] == 0


def test_jobs_run_the_seeds_of_one_hamaker_together_with_the_same_answer(
    tmp_path, capsys, runs, monkeypatch
):
    """--jobs 2: the seeds of each A go to InhalerProblem.run_parallel together (here a
    stand-in that finishes them in reverse order, as processes may), and the fit is the
    one-at-a-time fit's, run for run."""
    batches = []

    def run_parallel(self, points, names, jobs, on_done, log=print):
        batches.append((jobs, list(names)))
        for p, name in reversed(list(zip(points, names))):
            (result,) = self.run_group([p], names=[name])
            on_done(name, p, result)

    monkeypatch.setattr(InhalerProblem, "run_parallel", run_parallel)
    text = "target_hamaker = 2e-19\nseeds = [0, 1, 2]\nbracket = [1e-20, 1e-17]\n"
    cfg = _config(tmp_path, text)
    rc, _, err = _run(["fit", "--config", cfg, "--out", str(tmp_path / "one")], capsys)
    assert rc == 0, err
    assert batches == []
    rc, _, err = _run(["fit", "--config", cfg, "--out", str(tmp_path / "two"), "--jobs", "2"], capsys)
    assert rc == 0, err
    one, two = (json.loads((tmp_path / d / "fit.json").read_text()) for d in ("one", "two"))
    assert two["hamaker_J"] == one["hamaker_J"] and two["history"] == one["history"]
    assert len(batches) == two["evaluations"] + 1 and all(
        j == 2 and len(names) == 3 for j, names in batches
    )
    rc, _, err = _run(["fit", "--config", cfg, "--out", str(tmp_path / "x"), "--jobs", "0"], capsys)
    assert rc == 2 and "--jobs 0: must be >= 1" in err
