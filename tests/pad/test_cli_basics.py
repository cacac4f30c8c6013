from __future__ import annotations

import subprocess
import sys

from typer.testing import CliRunner

from pad import __version__
from pad.cli import app


def test_version_prints_package_version() -> None:
    result = CliRunner().invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.output.strip() == f"pad {__version__}"


def test_unknown_command_is_usage_error_exit_2() -> None:
    result = CliRunner().invoke(app, ["no-such-command"])
    assert result.exit_code == 2


def test_console_script_module_runs() -> None:
    proc = subprocess.run([sys.executable, "-m", "pad", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0
    assert "pad" in proc.stdout
