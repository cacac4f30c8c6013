"""`pad learn-primitives` and `pad learn` on the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from learning.kinesthetic import write_demonstrations
from learning.primitives import Primitive
from pad.cli import app
from perception.sim.teacher import teach


def _run(args: list[str]):
    return CliRunner().invoke(app, args)


def test_learn_primitives_simulated_writes_primitives_and_plots(tmp_path) -> None:
    out = tmp_path / "prims"
    r = _run(["learn-primitives", "--simulated", "--actions", "hammering,screwing", "--n-demos", "6",
              "--out", str(out), "--json", "--seed", "2"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(doc["primitives"]) == {"hammering", "screwing"}
    ham = doc["primitives"]["hammering"]
    assert ham["n_demos"] == 6 and ham["n_components"] == 3
    assert max(ham["end_std_mm"][:2]) < 2.0 and ham["end_error_mm"] < 2.0
    for p in ham["plots"]:
        assert (out / "hammering" / p.split("/")[-1]).read_bytes()[:4] == b"\x89PNG"
    prim = Primitive.load(out / "hammering")
    assert prim.action == "hammering" and prim.n_demos == 6
    assert len(list((out / "demos" / "screwing").glob("*.csv"))) == 6
    assert json.loads((out / "primitives.json").read_text())["actions"] == {"hammering": "hammering/", "screwing": "screwing/"}


def test_learn_primitives_from_a_folder_matches_the_library(tmp_path) -> None:
    demos = {"wrenching": teach("wrenching", n_demos=5, seed=1)}
    write_demonstrations(tmp_path / "demos", demos)
    r = _run(["learn-primitives", str(tmp_path / "demos"), "-o", str(tmp_path / "out"), "--no-plots", "--json"])
    assert r.exit_code == 0, r.output
    a = Primitive.load(tmp_path / "out" / "wrenching").generalize(np.eye(4))
    b = Primitive.fit(demos["wrenching"]).generalize(np.eye(4))
    assert np.allclose(a.poses, b.poses, atol=1e-6)  # CSV keeps 9 significant digits
    assert not list((tmp_path / "out" / "wrenching").glob("*.png"))


def test_learn_primitives_rejects_bad_input_with_one_line_exit_2(tmp_path) -> None:
    bad = tmp_path / "bad"
    (bad / "juggling").mkdir(parents=True)
    (bad / "juggling" / "a.csv").write_text("0,0,0,0,1,0,0,0\n1,0,0,0,1,0,0,0\n")
    cases = [
        ["learn-primitives", str(bad), "-o", str(tmp_path / "o1")],
        ["learn-primitives", str(tmp_path / "missing"), "-o", str(tmp_path / "o2")],
        ["learn-primitives", "-o", str(tmp_path / "o3")],
        ["learn-primitives", "--simulated", "--actions", "knitting", "-o", str(tmp_path / "o4")],
    ]
    nan = tmp_path / "nan" / "hammering"
    nan.mkdir(parents=True)
    (nan / "a.csv").write_text("t,x,y,z,qw,qx,qy,qz\n0,0,0,nan,1,0,0,0\n1,0,0,0,1,0,0,0\n")
    cases.append(["learn-primitives", str(tmp_path / "nan"), "-o", str(tmp_path / "o5")])
    short = tmp_path / "short" / "hammering"
    short.mkdir(parents=True)
    (short / "a.csv").write_text("0,0,0,0,1,0,0\n")
    cases.append(["learn-primitives", str(tmp_path / "short"), "-o", str(tmp_path / "o6")])
    expect = ["unknown action 'juggling'", "no such folder", "either a DEMOS folder", "unknown action 'knitting'",
              "NaN", "has 7 values"]
    for args, msg in zip(cases, expect, strict=True):
        r = _run(args)
        assert r.exit_code == 2, (args, r.output)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("pad: error: ") and msg in lines[0], lines


def test_learn_rejects_bad_demonstration_folders_before_any_training(tmp_path) -> None:
    (tmp_path / "empty").mkdir()
    broken = tmp_path / "broken"
    (broken / "turntable").mkdir(parents=True)
    (broken / "meta.json").write_text('{"camera": {"T_cam_turntable": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}}')
    cases = [
        ([str(tmp_path / "nope")], "no such demonstration folder"),
        ([str(tmp_path / "empty")], "meta.json: missing"),
        ([str(broken)], "at least two objects"),
    ]
    for demos, msg in cases:
        r = _run(["learn", *demos, "--out", str(tmp_path / "out")])
        assert r.exit_code == 2, r.output
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("pad: error: ") and msg in lines[0], lines
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_learn_recovers_the_paper_task_from_a_simulated_demonstration(tmp_path) -> None:
    demo = tmp_path / "demo"
    r = _run(["demonstrate", "--out", str(demo), "--seed", "1", "--json"])
    assert r.exit_code == 0, r.output
    r = _run(["learn", str(demo), "--out", str(tmp_path / "out"), "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    steps = [(s["action"], s["part"], s["reference"]) for s in doc["demonstrations"][0]["steps"]]
    assert steps == [("inserting", "bolt", "baseboard"), ("hammering", "bolt", "baseboard"),
                     ("wrenching", "bolt", "baseboard"), ("aligning", "nut", "cp3"),
                     ("inserting", "screw", "cp4"), ("screwing", "screw", "cp4")]
    assert (tmp_path / "out" / "problem.pddl").read_text().startswith("(define (problem demo)")
