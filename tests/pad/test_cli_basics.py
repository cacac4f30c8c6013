from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pad import __version__
from pad.cli import app

D = "domains/assembly/domain.pddl"
P = "domains/assembly/problems/paper.pddl"
REPO = Path(__file__).resolve().parents[2]


def _run(args: list[str]):  # type: ignore[no-untyped-def]
    return CliRunner().invoke(app, args)


def test_version_prints_package_version() -> None:
    result = _run(["--version"])
    assert result.exit_code == 0
    assert result.output.strip() == f"pad {__version__}"


def test_unknown_command_is_usage_error_exit_2() -> None:
    result = _run(["no-such-command"])
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == ["pad: error: No such command 'no-such-command'. (see 'pad --help')"]


def test_console_script_module_runs() -> None:
    proc = subprocess.run([sys.executable, "-m", "pad", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0
    assert "pad" in proc.stdout


@pytest.mark.parametrize("where", ["before", "after"])
def test_common_options_work_before_or_after_the_command(where: str) -> None:
    common = ["-q", "--json", "--seed", "3"]
    args = [*common, "planners"] if where == "before" else ["planners", *common]
    result = _run(args)
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)
    assert any(r["name"] == "fast-downward" for r in rows)
    assert result.stderr == ""


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite_numbers_are_bad_input(value: str) -> None:
    result = _run(["plan", D, P, "--timeout", value])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pad: error: --timeout: "), lines


def test_usage_error_is_one_line_naming_the_command() -> None:
    result = _run(["plan", D, P, "--zzz"])
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [
        "pad: error: No such option: --zzz (see 'pad plan --help')"]


def test_error_with_json_is_one_object_on_stdout() -> None:
    result = _run(["--json", "plan", D, P, "--timeout", "nan"])
    assert result.exit_code == 2
    doc = json.loads(result.stdout)
    assert doc == {"error": "--timeout: must be a finite number, got nan", "file": None, "line": None,
                   "col": None, "exit_code": 2}


def test_located_error_keeps_its_location_in_json(tmp_path: Path) -> None:
    bad = tmp_path / "bad.pddl"
    bad.write_text("(define (domain d)\n  (:requirements :strips)\n  (:action a :parameters (?x) :effect (p ?x)))\n")
    result = _run(["plan", str(bad), P, "--json"])
    assert result.exit_code == 2
    doc = json.loads(result.stdout.strip().splitlines()[-1])
    assert doc["file"] == str(bad) and isinstance(doc["line"], int) and isinstance(doc["col"], int)
    assert all(re.match(r"^\S+:\d+:\d+: error: ", ln) for ln in result.stderr.strip().splitlines())


def test_unwritable_output_is_refused_before_work(tmp_path: Path) -> None:
    folder = tmp_path / "plans"
    folder.mkdir()
    for out in ("/proc/pad-test/x.plan", str(tmp_path / "file.txt" / "x.plan")):
        (tmp_path / "file.txt").write_text("x")
        result = _run(["plan", D, P, "-o", out])
        assert result.exit_code == 2, result.output
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("pad: error: --out: "), lines
        assert "internal error" not in result.output


def test_help_imports_no_heavy_package() -> None:
    # `pad --help` must start fast: the command modules import heavy packages only when run.
    code = ("import sys, runpy; sys.argv = ['pad', '--help']\n"
            "try:\n    runpy.run_module('pad', run_name='__main__')\nexcept SystemExit:\n    pass\n"
            "heavy = {'numpy', 'open3d', 'mujoco', 'pinocchio', 'unified_planning', 'sklearn', 'hmmlearn',"
            " 'rosbags', 'scipy', 'numba', 'matplotlib', 'jsonschema', 'lark'}\n"
            "print(sorted(heavy & {m.split('.')[0] for m in sys.modules}))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "[]"


def test_every_output_option_is_checked_before_work() -> None:
    # --render and --export are outputs too ("Write ..."): refused before the simulation starts
    for opt in ("--render", "--export"):
        result = _run(["execute", D, P, "no-such.plan", "--scripts", "no-such.json", opt, "/proc/pad-test/x"])
        assert result.exit_code == 2, result.output
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"pad: error: {opt}: "), lines


def test_a_command_that_writes_says_where(tmp_path: Path) -> None:
    out = tmp_path / "paper.plan"
    result = _run(["plan", D, P, "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert f"wrote {out}" in result.stderr
    quiet = _run(["plan", D, P, "-o", str(tmp_path / "again.plan"), "-q"])
    assert quiet.exit_code == 0 and quiet.stderr == ""
