"""The README's commands agree with the CLI: every `jaxdpi ...` line in its code blocks
parses with the real parser (so no flag the README shows is missing or misspelt), the
files it names exist, and each sub-command's --help mentions the TOML sections the
README lists for it. Nothing runs: parsing only."""

import shlex
from pathlib import Path

import pytest

from jaxdpi.cli.main import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _code_block_commands():
    lines, fence = [], None
    for raw in README.splitlines():
        if raw.startswith("```"):
            fence = None if fence is not None else raw[3:].strip()
            continue
        if fence in ("bash", "sh", ""):
            line = raw.split("#", 1)[0].strip().split("&&")[-1].strip()
            if line.startswith("jaxdpi "):
                lines.append(line)
    return lines


COMMANDS = _code_block_commands()


def test_the_readme_shows_commands():
    # the scan itself must see the README's blocks, or every test below is vacuous
    assert len(COMMANDS) >= 10
    assert "jaxdpi microscale --out microscale_out" in COMMANDS


@pytest.mark.parametrize("command", COMMANDS)
def test_readme_command_parses(command):
    argv = shlex.split(command)[1:]
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse's error exit: a flag the CLI does not have
        pytest.fail(f"README command does not parse ({exc.code}): {command}")
    assert args.command == argv[0]
    config = getattr(args, "config", None)
    if config is not None:
        assert (ROOT / config).is_file(), f"README names a missing config: {config}"


@pytest.mark.parametrize(
    "command, sections",
    [
        ("microscale", "[agglomerate] [sweep] [params] [impact] [formation] [output]"),
    ],
)
def test_help_lists_the_sections_the_readme_lists(command, sections, capsys):
    assert sections in README
    with pytest.raises(SystemExit):
        build_parser().parse_args([command, "--help"])
    assert sections in " ".join(capsys.readouterr().out.split())
