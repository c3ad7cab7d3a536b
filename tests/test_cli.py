"""The CLI's shell: help, version, params, and how errors reach the user."""

from __future__ import annotations

import subprocess
import sys

from pipeline.cli import run


def test_help_lists_commands(capsys):
    """`softik --help` exits 0 and lists the params command."""
    assert run(["--help"]) == 0
    assert "params" in capsys.readouterr().out


def test_version_prints_version(capsys):
    """`softik --version` prints the package version."""
    assert run(["--version"]) == 0
    assert "softik 0.1.0" in capsys.readouterr().out


def test_unknown_command_is_usage_error(capsys):
    """An unknown command exits with code 2."""
    assert run(["no-such-command"]) == 2


def test_missing_params_file_is_one_line_error(capsys, tmp_path):
    """A missing params file gives one line on stderr and exit code 1."""
    code = run(["--params", str(tmp_path / "nope.toml"), "params"])
    err = capsys.readouterr().err
    assert code == 1
    assert err.count("\n") == 1 and "not found" in err and "Traceback" not in err


def test_invalid_toml_names_the_problem(capsys, tmp_path):
    """A params file that is not TOML is reported with the parser's line."""
    bad = tmp_path / "bad.toml"
    bad.write_text("[rig\nx = 1\n")
    assert run(["--params", str(bad), "params"]) == 1
    assert "invalid TOML" in capsys.readouterr().err


def test_params_table_prints_json(capsys, params_file):
    """`softik params compute` prints that table."""
    assert run(["--params", str(params_file), "params", "compute"]) == 0
    assert '"workers"' in capsys.readouterr().out


def test_console_script_exit_code_through_subprocess(params_file, tmp_path):
    """`python -m pipeline.cli` returns the same exit codes as the library entry point."""
    r = subprocess.run(
        [sys.executable, "-m", "pipeline.cli", "--params", str(tmp_path / "x.toml"), "params"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1
    assert r.stderr.startswith("error: ")
