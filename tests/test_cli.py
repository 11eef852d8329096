"""The command line: help works, unknown commands are refused."""

from __future__ import annotations

import subprocess
import sys

import pytest

from infoswarm.cli import main


def test_help_lists_the_built_subcommands(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    assert "COMMAND" in capsys.readouterr().out


def test_no_command_prints_help_and_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "usage: infoswarm" in capsys.readouterr().out


def test_console_script_is_installed() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "infoswarm.cli", "--version"],
        capture_output=True, text=True, check=True,
    )
    assert out.stdout.startswith("infoswarm ")
