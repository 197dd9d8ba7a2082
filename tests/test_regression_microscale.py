"""DF regression check (not a validation): a small fixed-seed microscale case against the
values a committed run recorded.

``tests/data/microscale_regression.json`` holds what ``jaxdpi microscale`` gave on
``tests/data/microscale_regression.toml`` (wall 90 deg, N = 13: 10 representative API of
weight 13, seeds 0-2, 0.2 and 1.0 m/s) at the commit, date and machine it names. Nothing
here says those numbers are right (that is the paper comparison in
experiments/MICROSCALE_NOTES.md); it says they did not change. A change to the physics,
the formation, the stopping rule or the observation is expected to move them: then
review the change and regenerate with ``python tests/data/make_microscale_regression.py
--force``, saying why in the commit.

Comparison. Every simulated API stands for 13 primaries, so DF and FPF are counts of
simulated API over 10: the counts, the cluster numbers, the step counts and the settled
flags must be equal exactly (an integer outcome either repeats or the dynamics changed).
DF and FPF themselves are then compared to 1e-15 relative (the one division by the
primary total, exact or one ulp), and the end times, sums of 2 ns steps, to 1e-12.
The same float64 arithmetic on another CPU or JAX version may round differently and, the
impacts being chaotic, change a count: the record names its machine and versions.
"""

import json
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / "data"
EXACT = ("seed", "speed", "n_sim", "detached_api", "fine_api", "n_clusters", "steps", "settled")


def _make():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "make_microscale_regression", DATA / "make_microscale_regression.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_microscale_df_regression_against_the_recorded_run(tmp_path):
    record = json.loads((DATA / "microscale_regression.json").read_text())
    assert record["config_toml"] == (DATA / "microscale_regression.toml").read_text(), (
        "the case's TOML changed after the record was made: regenerate the record"
    )
    make = _make()
    points, _ = make.run_case(tmp_path / "out")
    assert set(points) == set(record["points"])
    for name, want in record["points"].items():
        got = points[name]
        for key in EXACT:
            assert got[key] == want[key], (name, key, got[key], want[key], record["commit"])
        for key in ("df", "fpf"):
            np.testing.assert_allclose(got[key], want[key], rtol=1e-15, atol=0, err_msg=key)
        np.testing.assert_allclose(got["t_end"], want["t_end"], rtol=1e-12, atol=0)
    # the record is informative: not every seed and speed gives the same DF
    df = np.asarray(record["points"]["wall_90_N13_representative"]["df"])
    assert len(np.unique(df)) > 1


def test_the_record_is_not_replaced_silently(capsys):
    make = _make()
    assert make.RECORD.exists()
    before = make.RECORD.read_bytes()
    assert make.main([]) == 2  # no --force: refused before anything runs
    assert "--force" in capsys.readouterr().err
    assert make.RECORD.read_bytes() == before


@pytest.mark.parametrize("key", ["commit", "command", "date_utc", "machine", "jax_version"])
def test_the_record_says_where_it_came_from(key):
    record = json.loads((DATA / "microscale_regression.json").read_text())
    assert record[key] and "not a validation" in record["what"]
