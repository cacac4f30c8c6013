"""The README as a user reads it: its tour runs as written and leaves the checkout clean; its
command table and docs/cli.md name exactly the commands `pad` has; it stays short."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
#: Commands that finish in seconds: the fast test runs these lines of the tour.
FAST = {"planners", "plan", "validate", "check", "fmt", "scan", "register", "reach"}


def _blocks() -> list[str]:
    """The README's tour blocks: the bash blocks that run `pad` in a scratch folder."""
    text = README.read_text(encoding="utf-8")
    return [b for b in re.findall(r"```bash\n(.*?)```", text, flags=re.S) if "$(mktemp -d)" in b]


def _subcommand(line: str) -> str | None:
    code = line.split("#", 1)[0]
    return code.split(".venv/bin/pad ", 1)[1].split()[0] if ".venv/bin/pad " in code else None


def _script(block: str, keep: set[str] | None) -> str:
    """The block as a bash script run from the checkout; with ``keep``, only those pad lines."""
    pad = f"{shlex.quote(sys.executable)} -m pad"
    lines = []
    for line in block.splitlines():
        sub = _subcommand(line)
        if sub is not None and keep is not None and sub not in keep:
            continue
        lines.append(line.replace("./setup.sh && ", "").replace(".venv/bin/pad", pad))
    return "set -euo pipefail\n" + "\n".join(lines) + "\n"


CACHES = ("__pycache__", ".mypy_cache", ".ruff_cache", ".pytest_cache", ".venv")


def _new_files() -> set[str] | None:
    """Untracked and ignored paths of the checkout (caches aside): what a run could have added."""
    if shutil.which("git") is None or not (REPO / ".git").exists():
        return None
    proc = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all", "--ignored"], cwd=REPO,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        return None
    return {line[3:] for line in proc.stdout.splitlines()
            if line[:2] in ("??", "!!") and not any(c in line for c in CACHES)}


def _run_tour(tmp_path: Path, keep: set[str] | None) -> None:
    before = _new_files()
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), PYTHONPATH=str(REPO),
               TMPDIR=str(tmp_path))  # the tour's `mktemp -d` lands in pytest's folder
    for block in _blocks():
        proc = subprocess.run(["bash", "-c", _script(block, keep)], cwd=REPO, capture_output=True, text=True,
                              env=env, timeout=3600)
        assert proc.returncode == 0, f"{block}\n{proc.stderr[-3000:]}"
    after = _new_files()
    assert before == after, f"the tour wrote into the checkout: {sorted((after or set()) - (before or set()))}"


def test_readme_is_short_and_has_no_history() -> None:
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    assert not re.search(r"\bsession \d|\b20\d\d-\d\d-\d\d\b|\b\d{1,2} Dec\b|load average", text, flags=re.I)


def test_the_test_command_is_the_one_ci_runs() -> None:
    assert "./setup.sh && .venv/bin/python -m pytest -n 2\n" in README.read_text(encoding="utf-8")
    ci = REPO / ".ci" / "run"
    if ci.exists():
        assert ".venv/bin/python -m pytest -n 2" in ci.read_text(encoding="utf-8")


def test_tour_writes_only_into_its_scratch_folder() -> None:
    assert _blocks(), "the README has no tour"
    for block in _blocks():
        assert "OUT=$(mktemp -d)" in block
        for line in block.splitlines():
            sub = _subcommand(line)
            if sub is None:
                continue
            args = shlex.split(line.split("#", 1)[0])
            for opt in ("-o", "--out", "--render", "--export"):
                if opt in args:
                    assert args[args.index(opt) + 1].startswith("$OUT/"), line


def _commands() -> set[str]:
    from typer.main import get_command

    from pad.cli import app

    return set(get_command(app).commands)  # type: ignore[attr-defined]


@pytest.mark.parametrize("doc", ["README.md", "docs/cli.md"])
def test_command_tables_name_every_command_pad_has(doc: str) -> None:
    text = (REPO / doc).read_text(encoding="utf-8")
    table = set(re.findall(r"^\| `pad ([a-z-]+)", text, flags=re.M))
    assert table == _commands()


def test_tour_shows_the_main_commands() -> None:
    shown = {_subcommand(line) for block in _blocks() for line in block.splitlines()} - {None}
    expected = {"planners", "plan", "validate", "check", "fmt", "scan", "register", "recognize",
                "demonstrate", "learn", "learn-primitives", "execute", "reproduce", "demo"}
    assert expected <= shown, f"README lacks: {sorted(expected - shown)}"


def test_fast_tour_lines_run_and_leave_the_checkout_clean(tmp_path: Path) -> None:
    _run_tour(tmp_path, FAST)


@pytest.mark.slow
def test_whole_tour_runs_as_written_and_leaves_the_checkout_clean(tmp_path: Path) -> None:
    _run_tour(tmp_path, None)
