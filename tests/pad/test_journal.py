from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from domains.errors import InputError
from domains.reproduce import Table
from pad import runner
from pad.commands.pipeline import reproduce_tables

CALLS: list[int] = []


def _trials(quick: bool, seed: int) -> list[dict[str, int]]:
    return [{"index": i, "seed": seed + i} for i in range(4 if quick else 10)]


def _run(spec: dict[str, int]) -> dict[str, Any]:
    CALLS.append(spec["index"])
    return {"index": spec["index"], "value": (spec["seed"] * 7919) % 101, "pair": (1, 2)}


def _summary(results: list[dict[str, Any]]) -> dict[str, Any]:
    vals = [r["value"] for r in results]
    return {"values": vals, "pairs": [r["pair"] for r in results], "markdown": f"sum {sum(vals)}"}


def _plot(summary: dict[str, Any], out: Path) -> list[Path]:
    return []


TOY = Table("toy", _trials, _run, _summary, _plot)


@pytest.fixture
def toy(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(runner, "load_table", lambda name: TOY)
    CALLS.clear()


def _reproduce(out: Path, **kw: Any) -> dict[str, Any]:
    s: dict[str, Any] = reproduce_tables(["toy"], quick=False, seed=3, workers=1, ray_address=None, out=out,
                                         show_progress=False, **kw)["toy"]
    return s


def test_interleaved_order_is_a_permutation_whose_prefix_samples_every_group() -> None:
    order = runner.interleaved(1100)
    assert sorted(order) == list(range(1100))
    assert len({i // 100 for i in order[:16]}) == 11  # 11 objects x 100 trials: all in the first 16
    assert runner.interleaved(1) == [0]


def test_stopped_run_resumes_to_the_same_table(tmp_path: Path, toy: None) -> None:
    whole = _reproduce(tmp_path / "whole")
    assert whole["complete"] and whole["trials_done"] == 10
    assert whole["pairs"][0] == [1, 2]  # results as read back from the journal, resumed or not

    part = _reproduce(tmp_path / "part", max_trials=4)
    assert not part["complete"] and part["trials_done"] == 4
    assert (tmp_path / "part" / "toy.md").read_text().startswith("Partial run: 4 of 10")
    CALLS.clear()
    rest = _reproduce(tmp_path / "part", resume=True)
    assert len(CALLS) == 6  # only the trials the journal did not hold
    assert {k: rest[k] for k in ("values", "markdown", "complete")} == {k: whole[k] for k in ("values", "markdown", "complete")}


def test_a_torn_last_line_is_run_again(tmp_path: Path, toy: None) -> None:
    _reproduce(tmp_path, max_trials=3)
    log = tmp_path / "toy.trials.jsonl"
    with log.open("a") as fh:
        fh.write('{"index": 5, "resu')  # killed while writing
    CALLS.clear()
    done = _reproduce(tmp_path, resume=True)
    assert len(CALLS) == 7 and done["complete"]
    lines = log.read_text().splitlines()
    assert len(lines) == 11 and all(json.loads(x) for x in lines)


def test_resume_refuses_a_journal_of_another_run(tmp_path: Path, toy: None) -> None:
    _reproduce(tmp_path, max_trials=2)
    with pytest.raises(InputError, match=r"toy.trials.jsonl:1:1: error: journal of another run"):
        reproduce_tables(["toy"], quick=False, seed=4, workers=1, ray_address=None, out=tmp_path,
                         show_progress=False, resume=True)
    # without --resume a new run starts a new journal
    again = reproduce_tables(["toy"], quick=False, seed=4, workers=1, ray_address=None, out=tmp_path,
                             show_progress=False)["toy"]
    assert again["complete"]


def test_cli_resume_and_max_trials(tmp_path: Path, toy: None, monkeypatch: pytest.MonkeyPatch) -> None:
    from typer.testing import CliRunner

    from pad.cli import app

    monkeypatch.setitem(runner.TABLES, "toy", "tests:TOY")  # load_table is the fixture's stand-in
    out = str(tmp_path)
    first = CliRunner().invoke(app, ["reproduce", "toy", "--max-trials", "3", "--out", out, "--json"])
    assert first.exit_code == 0, first.output
    assert json.loads(first.stdout)["tables"]["toy"]["trials_done"] == 3
    CALLS.clear()
    rest = CliRunner().invoke(app, ["reproduce", "toy", "--resume", "--out", out, "--json"])
    assert rest.exit_code == 0 and len(CALLS) == 7
    assert json.loads(rest.stdout)["tables"]["toy"]["complete"]
    other = CliRunner().invoke(app, ["reproduce", "toy", "--resume", "--seed", "9", "--out", out])
    assert other.exit_code == 2 and "journal of another run" in other.output
