"""Every command the README shows runs and exits as documented (long ones with --quick)."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
FAST = {"planners", "plan", "validate", "check", "fmt", "scan", "register"}


def _commands() -> list[tuple[str, str]]:
    """(pad subcommand, shell line) for each `.venv/bin/pad` line of the README's bash blocks."""
    text = README.read_text(encoding="utf-8")
    lines: list[tuple[str, str]] = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            line = line.split("#", 1)[0].strip()
            if ".venv/bin/pad " in line:
                sub = line.split(".venv/bin/pad ", 1)[1].split()[0]
                lines.append((sub, line))
    return lines


COMMANDS = _commands()


def _run(line: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    # Run through a shell so the README's variables work; `pad` is this interpreter's.
    pad = f"{shlex.quote(sys.executable)} -m pad"
    # The set-up step is what this test environment already did.
    script = line.replace("./setup.sh && ", "").replace(".venv/bin/pad", pad)
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), PYTHONPATH=str(REPO))
    return subprocess.run(["bash", "-c", script], cwd=cwd, capture_output=True, text=True, env=env, timeout=1800)


def _workdir(tmp_path: Path) -> Path:
    # The README's paths are relative to the repository root: give each run a copy of what it reads.
    for name in ("domains",):
        (tmp_path / name).symlink_to(REPO / name)
    return tmp_path


def test_readme_shows_every_command() -> None:
    shown = {sub for sub, _ in COMMANDS}
    expected = {"planners", "plan", "validate", "check", "fmt", "scan", "register", "recognize",
                "demonstrate", "learn", "learn-primitives", "execute", "reproduce", "demo"}
    assert expected <= shown, f"README lacks: {sorted(expected - shown)}"


def test_fast_readme_commands_run(tmp_path: Path) -> None:
    cwd = _workdir(tmp_path)
    # Blocks build on each other (a plan file, a scan): run the fast lines in README order.
    ran = 0
    for text in re.findall(r"```bash\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S):
        prelude = [ln for ln in text.splitlines() if re.match(r"^[A-Z]+=", ln.strip())]
        for sub, line in _commands_in(text):
            if sub not in FAST:
                continue
            proc = _run("\n".join([*prelude, line]), cwd)
            assert proc.returncode == 0, f"{line}\n{proc.stderr[-2000:]}"
            ran += 1
    assert ran >= 6


def _commands_in(block: str) -> list[tuple[str, str]]:
    out = []
    for line in block.splitlines():
        line = line.split("#", 1)[0].strip()
        if ".venv/bin/pad " in line:
            out.append((line.split(".venv/bin/pad ", 1)[1].split()[0], line))
    return out


@pytest.mark.slow
def test_every_readme_command_runs_in_order_long_ones_quick(tmp_path: Path) -> None:
    cwd = _workdir(tmp_path)
    for text in re.findall(r"```bash\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S):
        prelude = [ln for ln in text.splitlines() if re.match(r"^[A-Z]+=", ln.strip())]
        for sub, line in _commands_in(text):
            if sub in {"demo", "reproduce"} and "--quick" not in line:
                line += " --quick"
            proc = _run("\n".join([*prelude, line]), cwd)
            assert proc.returncode == 0, f"{line}\n{proc.stderr[-2000:]}"
