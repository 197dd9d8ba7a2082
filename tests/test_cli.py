"""One face: ``jaxdpi`` with its sub-commands, one-line errors, configs checked first."""

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from jaxdpi.cli import config, main
from jaxdpi.cli import gas as gas_cli
from jaxdpi.cli import microscale as micro_cli

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_version_and_bare_command(capsys):
    import jaxdpi

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"jaxdpi {jaxdpi.__version__}"
    assert main([]) == 2
    err = capsys.readouterr().err
    assert "usage: jaxdpi" in err and "microscale" in err and "gas" in err


def test_python_dash_m_jaxdpi():
    r = subprocess.run(
        [sys.executable, "-m", "jaxdpi", "--version"], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0 and r.stdout.startswith("jaxdpi ")


@pytest.mark.parametrize(
    "argv,text",
    [
        (["demo", "--hamaker", "-1"], "argument --hamaker: must be >= 0, got -1"),
        (["demo", "--speed", "-1"], "argument --speed: must be > 0, got -1"),
        (["demo", "--n-api", "0"], "argument --n-api: must be >= 1, got 0"),
        (["demo", "--speed", "fast"], "argument --speed: expected float, got 'fast'"),
        (["microscale", "--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_user_mistakes_are_one_line_and_exit_2(argv, text, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert text in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_errors_raised_by_a_run_are_one_line(tmp_path, capsys):
    bad = tmp_path / "c.toml"
    bad.write_text("[gas]\nspacing = 2e-3\n")  # passes the schema, fails the grid check
    assert main(["gas", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jaxdpi gas: error:") and "spacing" in err[0]
    assert not (tmp_path / "o").exists()


def test_schema_names_unknown_keys_and_wrong_types():
    sch = micro_cli.schema()
    with pytest.raises(config.ConfigError) as e:
        config.check({"sweep": {"sped": [1.0]}}, sch, "c.toml")
    msg = str(e.value)
    assert "unknown key 'sped' in [sweep]" in msg and "did you mean 'speeds'?" in msg
    assert "valid keys: tests, factors, speeds, seeds" in msg
    with pytest.raises(
        config.ConfigError, match=r"unknown section \[param\].*did you mean 'params'"
    ):
        config.check({"param": {}}, sch)
    with pytest.raises(config.ConfigError, match="hamakr.*did you mean 'hamaker'"):
        config.check({"params": {"hamakr": 1e-19}}, sch)
    with pytest.raises(
        config.ConfigError, match=r"\[params\] hamaker: expected a number \[J\], got 'x' \(str\)"
    ):
        config.check({"params": {"hamaker": "x"}}, sch)
    with pytest.raises(config.ConfigError, match=r"\[sweep\] factors: expected a list of integers"):
        config.check({"sweep": {"factors": [1.5]}}, sch)
    with pytest.raises(config.ConfigError, match=r"\[output\] frames: expected true or false"):
        config.check({"output": {"frames": 1}}, sch)
    with pytest.raises(config.ConfigError, match=r"\[params\] poisson: must be > -1 and < 0.5"):
        config.check({"params": {"poisson": 0.5}}, sch)
    with pytest.raises(config.ConfigError, match="'wal_90' is not one of .*did you mean 'wall_90'"):
        config.check({"sweep": {"tests": ["wal_90"]}}, sch)


def test_print_config_is_the_full_default_and_reads_back(capsys):
    assert main(["microscale", "--print-config"]) == 0
    text = capsys.readouterr().out
    assert "# Hamaker constant; unit J; >= 0" in text and "# young_wall = ..." in text
    back = config.resolve(tomllib.loads(text), micro_cli.schema())
    assert back == micro_cli.resolve_config()
    assert main(["gas", "--print-config", "--time", "1e-3"]) == 0
    gas = tomllib.loads(capsys.readouterr().out)["gas"]
    assert gas["time"] == 1e-3 and gas["spacing"] == 0.5e-3 and "dt" not in gas


def test_example_configs_load_and_validate():
    from jaxdpi.scenarios.microscale import Plan

    cfg = micro_cli.resolve_config(EXAMPLES / "microscale.toml")
    plan = Plan(cfg)  # the deeper checks (factors divide n_api, speeds, tests)
    assert [p[0] for p in plan.points()] == [
        "wall_90_N13_representative",
        "wall_45_N13_representative",
    ]
    gas = config.load(EXAMPLES / "gas.toml", gas_cli.schema())["gas"]
    from jaxdpi.cfd import screen_haler

    params = screen_haler(gas["spacing"], peak_flow_lpm=gas["flow_lpm"], model=gas["model"])
    assert params.config.spacing == gas["spacing"]
