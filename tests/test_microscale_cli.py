"""The ``jaxdpi microscale`` command and the Fig. 4 experiment's table.

The tiny configuration matches tests/test_impact.py's layout (N = 13, 3 seeds, 2 speeds)
so that, in one pytest session, the compiled programs are reused.
"""

import os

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


def test_fig4_table_reports_the_sweep_and_frames_are_written(tmp_path):
    """The Fig. 4 experiment's ``table.md`` (:func:`jaxdpi.scenarios.microscale.fig4_table`)
    of a tiny sweep with frames: each row carries the DF and FPF mean and std over the seeds
    of that speed as stored in results.h5."""
    from jaxdpi.io.hdf5_results import read_results
    from jaxdpi.scenarios.microscale import fig4_table

    cfg = write(tmp_path, TINY + "[output]\nframes = true\n")
    out = tmp_path / "out"
    assert main(["microscale", "--config", cfg, "--out", str(out), "--no-progress"]) == 0
    assert (out / "wall_90_N13_representative.xdmf").exists()
    assert (out / "fig4_df.png").stat().st_size > 0
    results = read_results(out / "results.h5")
    text = fig4_table(results, 12.0, "python experiments/fig4_microscale.py --smoke")
    assert "Command: `python experiments/fig4_microscale.py --smoke`" in text
    assert "Machine: " in text and "Wall time: 12 s" in text
    d = results["wall_90_N13_representative"]
    df, fpf = np.asarray(d["df"]), np.asarray(d["fpf"])
    for i, v in enumerate(d["speed"]):
        row = (
            f"| wall_90_N13_representative | {v:.2f} | {df[:, i].mean():.3f} | "
            f"{df[:, i].std():.3f} | {fpf[:, i].mean():.3f} | {fpf[:, i].std():.3f} |"
        )
        assert row in text, (row, text)
