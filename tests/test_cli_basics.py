"""The CLI contract that every command shares: version, help, one-line errors with exit 2."""

import subprocess
import sys

from typer.testing import CliRunner

from harvest import __version__
from harvest.cli import app

runner = CliRunner()


def test_version():
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.output.strip() == f"harvest {__version__}"


def test_unknown_option_is_one_error_line_exit_2():
    result = runner.invoke(app, ["--no-such-option"])
    assert result.exit_code == 2
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "Traceback" not in result.output


def test_console_script_runs_as_module():
    out = subprocess.run([sys.executable, "-m", "harvest.cli", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and __version__ in out.stdout
