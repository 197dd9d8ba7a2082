"""The ``jaxdpi microscale`` command and the Fig. 4 experiment's smoke mode.

The tiny configuration matches tests/test_impact.py's layout (N = 13, 3 seeds, 2 speeds)
so that, in one pytest session, the compiled programs are reused.
"""

import importlib.util
import os
from pathlib import Path

import h5py
import numpy as np
import pytest

from jaxdpi.cli import main

TINY = """
[sweep]
tests = ["wall_90"]
factors = [13]
speeds = [0.2, 1.0]
seeds = 3
[impact]
check_every = 5e-6
min_after_contact = 10e-6
max_time = 80e-6
"""


def write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_help_lists_options(capsys):
    with pytest.raises(SystemExit) as e:
        main(["microscale", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--config", "--out", "--quick"):
        assert opt in out


def test_run_writes_results_and_resumes(tmp_path, capsys):
    cfg = write(tmp_path, TINY)
    out = tmp_path / "out"
    assert main(["microscale", "--config", cfg, "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr()
    assert "wall_90_N13_representative" in printed.out and "DF mean" in printed.out
    with h5py.File(out / "results.h5") as f:
        g = f["points/wall_90_N13_representative"]
        df, fpf = g["df"][()], g["fpf"][()]
        assert df.shape == (3, 2) and np.all(fpf <= df + 1e-12)
        assert "config_toml" in f.attrs
    assert (out / "fig4_df.png").stat().st_size > 0
    mtime = os.path.getmtime(out / "results.h5")
    assert (
        main(["microscale", "--config", cfg, "--out", str(out), "--no-progress", "--no-plot"]) == 0
    )
    assert "skipped" in capsys.readouterr().err
    assert os.path.getmtime(out / "results.h5") == mtime  # nothing rewritten


@pytest.mark.parametrize(
    "extra,word",
    [
        ("[sweep]\nspeeds = [0.5, 0.0]\n", "speed"),
        ("[sweep]\nfactors = [3]\n", "coarsening factor"),
        ("[impact]\ncutoff = -5e-6\n", "cutoff"),
        ('[sweep]\ntests = ["floor"]\n', "[sweep] tests"),
        ("[sweep]\nsped = [1.0]\n", "did you mean 'speeds'?"),
        ('[params]\nhamaker = "strong"\n', "expected a number [J]"),
    ],
)
def test_bad_config_is_named_and_writes_nothing(tmp_path, capsys, extra, word):
    cfg = write(tmp_path, extra)
    out = tmp_path / "out"
    assert main(["microscale", "--config", cfg, "--out", str(out), "--no-progress"]) == 2
    assert word in capsys.readouterr().err
    assert not out.exists()


def test_unwritable_output_folder(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    cfg = write(tmp_path, TINY)
    assert (
        main(["microscale", "--config", cfg, "--out", str(blocker / "sub"), "--no-progress"]) == 2
    )
    assert "output folder" in capsys.readouterr().err


def test_experiment_smoke_mode(tmp_path):
    path = Path(__file__).resolve().parents[1] / "experiments" / "fig4_microscale.py"
    spec = importlib.util.spec_from_file_location("fig4_microscale", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--smoke", "--out", str(tmp_path), "--no-progress"]) == 0
    text = (tmp_path / "table.md").read_text()
    assert "wall_90_N13_representative" in text and "Machine" in text
    assert (tmp_path / "wall_90_N13_representative.xdmf").exists()
    assert (tmp_path / "fig4_df.png").exists()
